#!/usr/bin/env python3
"""Compare two domain.bin files field by field except PrecomputeStats' timings.

Usage: scripts/compare-domain.py A/domain.bin B/domain.bin  (exit 0: same)

Two precomputes of the same settings differ only by the statistics'
seconds_* fields, and so by the checksum; this checks everything else is
equal to the bit.

Layout (src/driving/cache.rs): MAGIC(8) FORMAT(u32) KEY(32) LEN(u64) BLAKE3(32)
PAYLOAD(LEN). Format 2 (postcard): the payload ends with the stats, whose
last three fields are seconds_goal_only, seconds_specific and
seconds_selection, each an f64 as its 8 little-endian bytes; everything
before those 24 bytes is compared byte for byte. Format 1 (the codec
written by hand): the stats are JSON behind a u32 length prefix, the last
field; everything before that prefix is compared byte for byte and the JSON
as parsed values with exactly the seconds_* keys removed. Each file's own
checksum is verified when the `blake3` Python package is installed (pip
install blake3); the output says whether it was."""
import json, struct, sys, hashlib

def parse(path):
    data = open(path, 'rb').read()
    assert data[:8] == b'EXEMPLAR', 'magic'
    version, = struct.unpack_from('<I', data, 8)
    key = data[12:44]
    n, = struct.unpack_from('<Q', data, 44)
    checksum = data[52:84]
    payload = data[84:]
    assert len(payload) == n, 'payload length'
    try:
        import blake3
        assert blake3.blake3(payload).digest() == checksum, 'checksum'
        checked = True
    except ImportError:
        checked = False
    if version == 1:
        start = payload.rfind(b'{"environments":')
        assert start >= 4
        slen, = struct.unpack_from('<I', payload, start - 4)
        assert start + slen == len(payload), 'stats JSON is not the last field'
        stats = json.loads(payload[start:])
        return version, key, payload[:start - 4], stats, checked
    assert version == 2, f'format {version}'
    names = ['seconds_goal_only', 'seconds_specific', 'seconds_selection']
    stats = dict(zip(names, struct.unpack_from('<3d', payload, len(payload) - 24)))
    return version, key, payload[:-24], stats, checked

a, b = parse(sys.argv[1]), parse(sys.argv[2])
timing = lambda s: {k: v for k, v in s.items() if not k.startswith('seconds_')}
ok = True
for what, x, y in [('format', a[0], b[0]), ('key', a[1], b[1])]:
    if x != y:
        print(f'{what} differs'); ok = False
if a[2] != b[2]:
    i = next((i for i, (p, q) in enumerate(zip(a[2], b[2])) if p != q), min(len(a[2]), len(b[2])))
    print(f'binary payload differs (lengths {len(a[2])}, {len(b[2])}; first at byte {i})'); ok = False
if timing(a[3]) != timing(b[3]):
    print('stats differ:', timing(a[3]), timing(b[3])); ok = False
dropped = sorted(set(a[3]) - set(timing(a[3])))
print('timings:', {k: round(v, 2) for k, v in a[3].items() if k in dropped},
      {k: round(v, 2) for k, v in b[3].items() if k in dropped})
print(f'binary part: {len(a[2])} bytes, sha256 {hashlib.sha256(a[2]).hexdigest()[:16]}; '
      f'stats compared without {dropped}; checksums verified: {a[4] and b[4]}')
print('SAME' if ok else 'DIFFERENT')
sys.exit(0 if ok else 1)
