#!/usr/bin/env python3
"""Checks relative links in README.md and docs/*.md (run from the
repository root: python3 scripts/check-links.py): the file exists and,
for a #anchor into a Markdown file, a heading with that GitHub anchor."""
import re, sys, pathlib, unicodedata

root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else '.')
files = [root / 'README.md'] + sorted((root / 'docs').glob('*.md'))

def slug(h):
    h = h.strip().lower()
    # GitHub: drop punctuation (keep letters, digits, spaces, '-', '_'), spaces -> '-'
    out = []
    for ch in h:
        cat = unicodedata.category(ch)
        if ch in ' -_' or cat[0] in 'LN':
            out.append(ch)
    return ''.join(out).replace(' ', '-')

def anchors(path):
    seen, result, fence = {}, set(), False
    for line in path.read_text().splitlines():
        if line.startswith('```'):
            fence = not fence
        if fence:
            continue
        m = re.match(r'^(#{1,6})\s+(.*?)\s*#*\s*$', line)
        if m:
            text = re.sub(r'\[([^\]]*)\]\([^)]*\)', r'\1', m.group(2))  # links -> text
            text = text.replace('`', '').replace('\\', '').replace('*', '')
            s = slug(text)
            n = seen.get(s, 0); seen[s] = n + 1
            result.add(s if n == 0 else f'{s}-{n}')
    return result

link = re.compile(r'\[(?:[^\]\\]|\\.)*\]\(([^)\s]+)(?:\s+"[^"]*")?\)')
bad = checked = 0
for f in files:
    fence = False
    for no, line in enumerate(f.read_text().splitlines(), 1):
        if line.startswith('```'):
            fence = not fence
        if fence:
            continue
        for target in link.findall(line):
            if re.match(r'^[a-z]+:', target) or target.startswith('/'):
                continue  # external or site-absolute
            checked += 1
            path, _, frag = target.partition('#')
            dest = (f.parent / path).resolve() if path else f
            if not dest.exists():
                print(f'{f.relative_to(root)}:{no}: missing file {target}'); bad += 1
                continue
            if frag and dest.suffix == '.md' and frag not in anchors(dest):
                print(f'{f.relative_to(root)}:{no}: missing anchor {target}'); bad += 1
print(f'{checked} relative links checked in {len(files)} files, {bad} broken')
sys.exit(1 if bad else 0)
