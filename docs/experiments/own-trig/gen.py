# Writes src/tables.rs: sin and cos of i/64 (|i| <= 48), tan and 1 + tan^2
# of i/64 (|i| <= 32), and pi/2 as two doubles, each rounded from 300-bit MPFR.
import gmpy2
from gmpy2 import mpfr
gmpy2.get_context().precision = 300
def dd(v):
    hi = float(v)
    lo = float(v - mpfr(hi))
    return hi, lo
out = []
out.append("// sin and cos of d_i = i/64, i = -48..=48: [s_hi, s_lo, c_hi, c_lo]")
out.append("pub const SC: [[f64; 4]; 97] = [")
for i in range(-48, 49):
    d = mpfr(i) / 64
    s = dd(gmpy2.sin(d)); c = dd(gmpy2.cos(d))
    out.append("    [%r, %r, %r, %r]," % (s[0], s[1], c[0], c[1]))
out.append("];")
out.append("// tan of x_i = i/64, i = -32..=32, and 1 + tan^2: [t_hi, t_lo, k_hi, k_lo]")
out.append("pub const TK: [[f64; 4]; 65] = [")
for i in range(-32, 33):
    x = mpfr(i) / 64
    t = gmpy2.tan(x)
    a = dd(t); b = dd(1 + t * t)
    out.append("    [%r, %r, %r, %r]," % (a[0], a[1], b[0], b[1]))
out.append("];")
hp = gmpy2.const_pi() / 2
h0, h1 = dd(hp)
out.append("pub const HP0: f64 = %r;\npub const HP1: f64 = %r;" % (h0, h1))
open("src/tables.rs", "w").write("\n".join(out) + "\n")
print(h0, h1)
