//! Sine, cosine and tangent of one's own that return glibc's bits: a
//! table-based double-double evaluation (about 2^-62 relative), whose result
//! is returned where the true value is farther than D_* ulp from a rounding
//! midpoint (there glibc's result is the correctly rounded one), and glibc's
//! own call elsewhere. `margin` measures how far from a midpoint glibc's
//! misrounded results are; `check` compares the hybrid with glibc bit for
//! bit and counts the fallbacks; `bench` times both, per call and in a
//! dependent chain like a rollout's step. Findings: docs/model.md.
mod tables;
use std::time::Instant;
use tables::*;

const ROUND: f64 = 6755399441055744.0; // 1.5 * 2^52

#[inline(always)]
fn fast_two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    (s, b - (s - a))
}

/// Whether hi + lo, |lo| below half an ulp of hi, is farther than delta ulp from a rounding midpoint.
#[inline(always)]
fn clear(hi: f64, lo: f64, delta: f64) -> bool {
    let bits = hi.to_bits();
    let e = f64::from_bits(bits & 0x7ff0_0000_0000_0000);
    (bits & 0x000f_ffff_ffff_ffff) != 0 && lo.abs() < e * ((0.5 - delta) * f64::EPSILON)
}

/// The nearest k/64 to x, as k, and x - k/64 (exact: both are multiples of
/// x's ulp, or of k/64's, and the difference is at most 1/128).
#[inline(always)]
fn reduce(x: f64) -> (i32, f64) {
    let t = x.mul_add(64.0, ROUND);
    let k = (t.to_bits() as u32) as i32;
    (k, x - (t - ROUND) * (1.0 / 64.0))
}

/// ((sin hi, sin lo), (cos hi, cos lo)): sin x and cos x as unevaluated sums,
/// through d = pi/2 - x (exact for x in 0.82..2.32) and the table at d's
/// nearest k/64.
#[inline(always)]
pub fn sc_parts(x: f64) -> ((f64, f64), (f64, f64)) {
    let (k, r) = reduce(HP0 - x);
    let [s_hi, s_lo, c_hi, c_lo] = SC[(k + 48) as usize];
    let r2 = r * r;
    // sin r = r + r^3 P, cos r = 1 + r^2 Q
    let p = (r2.mul_add(-1.0 / 5040.0, 1.0 / 120.0)).mul_add(r2, -1.0 / 6.0);
    let q = (r2
        .mul_add(1.0 / 40320.0, -1.0 / 720.0)
        .mul_add(r2, 1.0 / 24.0))
    .mul_add(r2, -0.5);
    let r3p = r2 * r * p;
    let r2q = r2 * q;
    let sr_rest = HP1 + r3p; // sin r - r_hi
    // cos x = sin d = S cos r + C sin r
    let m = c_hi * r;
    let m_e = c_hi.mul_add(r, -m);
    let (s1, e1) = fast_two_sum(s_hi, m);
    let lo1 = e1 + (m_e + s_lo + c_lo.mul_add(r, c_hi.mul_add(sr_rest, s_hi * r2q)));
    let cos_hi = s1 + lo1;
    let cos_lo = lo1 - (cos_hi - s1);
    // sin x = cos d = C cos r - S sin r
    let n = s_hi * r;
    let n_e = s_hi.mul_add(r, -n);
    let (s2, e2) = fast_two_sum(c_hi, -n);
    let lo2 = e2 + (c_lo - n_e - s_lo * r + c_hi.mul_add(r2q, -(s_hi * sr_rest)));
    let sin_hi = s2 + lo2;
    let sin_lo = lo2 - (sin_hi - s2);
    ((sin_hi, sin_lo), (cos_hi, cos_lo))
}

const D_SIN: f64 = 0.05;
const D_COS: f64 = 0.05;
const D_TAN: f64 = 0.08;

#[inline(always)]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if x >= 0.82 && x <= 2.32 {
        let ((sh, sl), (ch, cl)) = sc_parts(x);
        let sok = clear(sh, sl, D_SIN);
        let cok = clear(ch, cl, D_COS);
        if sok && cok {
            return (sh, ch);
        }
        return (
            if sok { sh } else { libm_sin(x) },
            if cok { ch } else { libm_cos(x) },
        );
    }
    libm_sc(x)
}

#[inline(never)]
fn libm_sin(x: f64) -> f64 {
    x.sin()
}
#[inline(never)]
fn libm_cos(x: f64) -> f64 {
    x.cos()
}
#[inline(never)]
fn libm_sc(x: f64) -> (f64, f64) {
    x.sin_cos()
}
#[inline(never)]
fn libm_tan(x: f64) -> f64 {
    x.tan()
}

/// (tan hi, tan lo): tan x as an unevaluated sum, through the table at x's
/// nearest k/64 (|x| <= 0.5).
#[inline(always)]
pub fn tan_parts(x: f64) -> (f64, f64) {
    let (k, r) = reduce(x);
    let [t_hi, t_lo, k_hi, k_lo] = TK[(k + 32) as usize];
    let r2 = r * r;
    // tan r = r + r^3 P
    let p =
        ((r2.mul_add(62.0 / 2835.0, 17.0 / 315.0)).mul_add(r2, 2.0 / 15.0)).mul_add(r2, 1.0 / 3.0);
    let r3p = r2 * r * p;
    let tr = r + r3p;
    let frac = t_hi * tr * tr / (1.0 - t_hi * tr);
    let m = k_hi * r;
    let m_e = k_hi.mul_add(r, -m);
    let (s, e) = fast_two_sum(t_hi, m);
    let lo = e + (m_e + t_lo + k_lo.mul_add(r, k_hi * (r3p + frac)));
    let hi = s + lo;
    (hi, lo - (hi - s))
}

#[inline(always)]
pub fn tan(x: f64) -> f64 {
    if x.abs() <= 0.5 {
        let (h, l) = tan_parts(x);
        if clear(h, l, D_TAN) {
            return h;
        }
    }
    libm_tan(x)
}

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn unif(&mut self) -> f64 {
        (self.next() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args
        .get(2)
        .map(|s| s.parse().unwrap())
        .unwrap_or(10_000_000);
    match args[1].as_str() {
        "check" => {
            let mut rng = Rng(0x9E3779B97F4A7C15);
            let (mut bad, mut fb_s, mut fb_c, mut fb_t) = (0usize, 0usize, 0usize, 0usize);
            for i in 0..n {
                // headings: 1.0..2.2 uniform, and dense near pi/2
                let h = if i % 2 == 0 {
                    1.0 + 1.2 * rng.unif()
                } else {
                    HP0 + (rng.unif() - 0.5) * 0.02
                };
                let (s, c) = sin_cos(h);
                let (gs, gc) = libm_sc(h);
                let ((sh, sl), (ch, cl)) = sc_parts(h);
                if !clear(sh, sl, D_SIN) {
                    fb_s += 1
                }
                if !clear(ch, cl, D_COS) {
                    fb_c += 1
                }
                if s.to_bits() != gs.to_bits() || c.to_bits() != gc.to_bits() {
                    bad += 1;
                    if bad < 10 {
                        println!("sincos mismatch {h:e}: {s:e} {gs:e} {c:e} {gc:e}");
                    }
                }
                let st = if i % 2 == 0 {
                    (rng.unif() - 0.5) * 0.6
                } else {
                    (rng.unif() - 0.5) * 0.02
                };
                let tt = tan(st);
                let gt = libm_tan(st);
                let (th, tl) = tan_parts(st);
                if !clear(th, tl, D_TAN) {
                    fb_t += 1
                }
                if tt.to_bits() != gt.to_bits() {
                    bad += 1;
                    if bad < 10 {
                        println!("tan mismatch {st:e}: {tt:e} {gt:e}");
                    }
                }
            }
            println!(
                "n={n} bad={bad} fallback sin {:.3}% cos {:.3}% tan {:.3}%",
                100.0 * fb_s as f64 / n as f64,
                100.0 * fb_c as f64 / n as f64,
                100.0 * fb_t as f64 / n as f64
            );
        }
        "margin" => {
            // where glibc differs from round(hi+lo): how far from the midpoint
            let mut rng = Rng(12345);
            let (mut ms, mut mc, mut mt) = (0.0f64, 0.0f64, 0.0f64);
            let (mut ds, mut dc, mut dt) = (0usize, 0usize, 0usize);
            let dist = |hi: f64, lo: f64| {
                let e = f64::from_bits(hi.to_bits() & 0x7ff0_0000_0000_0000) * f64::EPSILON;
                0.5 - lo.abs() / e
            };
            for i in 0..n {
                let h = if i % 2 == 0 {
                    1.0 + 1.2 * rng.unif()
                } else {
                    HP0 + (rng.unif() - 0.5) * 0.02
                };
                let ((sh, sl), (ch, cl)) = sc_parts(h);
                let (gs, gc) = libm_sc(h);
                if gs != sh {
                    ds += 1;
                    ms = ms.max(dist(sh, sl));
                }
                if gc != ch {
                    dc += 1;
                    mc = mc.max(dist(ch, cl));
                }
                let st = if i % 2 == 0 {
                    (rng.unif() - 0.5) * 0.6
                } else {
                    (rng.unif() - 0.5) * 0.02
                };
                let (th, tl) = tan_parts(st);
                let gt = libm_tan(st);
                if gt != th {
                    dt += 1;
                    mt = mt.max(dist(th, tl));
                }
            }
            println!(
                "n={n} differ sin {ds} (max dist {ms:.4} ulp) cos {dc} ({mc:.4}) tan {dt} ({mt:.4})"
            );
        }
        "bench" => {
            let mut rng = Rng(777);
            let hs: Vec<f64> = (0..1024).map(|_| 1.2 + 0.7 * rng.unif()).collect();
            let ss: Vec<f64> = (0..1024).map(|_| (rng.unif() - 0.5) * 0.4).collect();
            for round in 0..2 {
                // Per call, over independent inputs.
                let g = per_call(n, &hs, |h| {
                    let (s, c) = libm_sc(h);
                    s + c
                });
                let f = per_call(n, &hs, |h| {
                    let (s, c) = sin_cos(h);
                    s + c
                });
                let fp = per_call(n, &hs, |h| {
                    let ((s, _), (c, _)) = sc_parts(h);
                    s + c
                });
                let gt = per_call(n, &ss, libm_tan);
                let ft = per_call(n, &ss, tan);
                let ftp = per_call(n, &ss, |s| tan_parts(s).0);
                // A dependent chain like a rollout's step.
                let gchain = chain(n, &ss, f64::tan, f64::sin_cos);
                let fchain = chain(n, &ss, tan, sin_cos);
                let pchain = chain(
                    n,
                    &ss,
                    |s| tan_parts(s).0,
                    |h| {
                        let ((s, _), (c, _)) = sc_parts(h);
                        (s, c)
                    },
                );
                if round == 1 {
                    println!("parts only: sincos {fp:.2} tan {ftp:.2} chain {pchain:.2}");
                    println!(
                        "ns/call: sincos glibc {g:.2} ours {f:.2}; tan glibc {gt:.2} ours {ft:.2}; chain step glibc {gchain:.2} ours {fchain:.2}"
                    );
                }
            }
        }
        _ => {}
    }
}

/// Nanoseconds a call of `f` over `inputs`, n calls in all.
#[inline(always)]
fn per_call(n: usize, inputs: &[f64], f: impl Fn(f64) -> f64) -> f64 {
    let t0 = Instant::now();
    let mut acc = 0.0;
    for _ in 0..n / inputs.len() {
        for &x in inputs {
            acc += f(x);
        }
    }
    std::hint::black_box(acc);
    t0.elapsed().as_secs_f64() / n as f64 * 1e9
}

/// Nanoseconds a step of n rollout-like steps, each heading depending on the
/// last through `tan` and `sin_cos` (kept within 1.2..1.9).
#[inline(always)]
fn chain(
    n: usize,
    steering: &[f64],
    tan: impl Fn(f64) -> f64,
    sin_cos: impl Fn(f64) -> (f64, f64),
) -> f64 {
    let t0 = Instant::now();
    let mut st = [0.0, 0.0, HP0, 50.0, 0.0];
    for i in 0..n {
        let w = steering[i % steering.len()] * 0.5;
        let steer = st[4] * 0.9 + 0.1 * w;
        let v = st[3];
        let mut h = st[2] + 0.1 * v * tan(steer) / 8.0;
        if h > 1.9 {
            h -= 0.7
        } else if h < 1.2 {
            h += 0.7
        }
        let (sh, ch) = sin_cos(h);
        st = [st[0] + 0.1 * v * ch, st[1] + 0.1 * v * sh, h, v, steer];
    }
    std::hint::black_box(st);
    t0.elapsed().as_secs_f64() / n as f64 * 1e9
}
