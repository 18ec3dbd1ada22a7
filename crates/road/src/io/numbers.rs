//! Fast formatting of the two number formats roadrec writes, byte for byte what `{:.12e}` and
//! `{:.9}` give. The value is scaled by a power of ten in floating point and rounded to an
//! integer of 13 significant digits (or 9 decimals); where the scaled value lies too close to a
//! rounding tie for that rounding to be sure (within the bound of its floating-point error), or
//! the value is zero, subnormal, not finite or outside the powers tabulated, the standard
//! formatter decides. Writing numbers was a fifth of a streamed recovery's time.
//!
//! [`round_scientific`] and [`round_fixed9`] give the value a reader parses back from that text,
//! without the text (a table kept in memory for the Python package, equal to the file's).

use std::io::Write;

/// `10^k`, exact for `k <= 22`.
const POWERS: [f64; 23] =
    [1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22];

/// `a 10^k` with a bound on its absolute rounding error, for `|k| <= 44`.
fn scaled(a: f64, k: i32) -> Option<(f64, f64)> {
    let (n, roundings) = (k.unsigned_abs() as usize, if k.unsigned_abs() <= 22 { 1.0 } else { 3.0 });
    if n > 44 {
        return None;
    }
    let p = if n <= 22 { POWERS[n] } else { POWERS[22] * POWERS[n - 22] };
    let s = if k >= 0 { a * p } else { a / p };
    Some((s, s * roundings * f64::EPSILON))
}

/// `s >= 0` rounded to an integer when the rounding is certain despite an error of `bound`
/// (by truncation, exact below 2^53: without SSE4.1 `floor` and `round` are library calls).
fn certain_round(s: f64, bound: f64) -> Option<u64> {
    if !(s < 9.0e15) {
        return None;
    }
    let whole = s as u64;
    let fraction = s - whole as f64;
    if (fraction - 0.5).abs() <= 2.0 * bound + 1e-300 {
        return None;
    }
    Some(whole + u64::from(fraction > 0.5))
}

/// `floor(log10 a)` for a positive normal `a`, or one less: from the binary exponent, as
/// `floor(e log10 2)` (`1233 / 4096` is `log10 2` to 5e-6, which over `|e| <= 1023` moves it by
/// less than one), plus one where the mantissa carries `a` past the next power of ten (within
/// the powers tabulated). [`scientific_parts`] corrects it by its digit count.
fn decimal_exponent(a: f64) -> i32 {
    let binary = ((a.to_bits() >> 52) & 0x7ff) as i32 - 1023;
    let k = (binary * 1233) >> 12;
    match usize::try_from(k + 1) {
        Ok(next) if next < POWERS.len() && a >= POWERS[next] => k + 1,
        _ => k,
    }
}

/// Appends the decimal digits of `n`.
fn push_integer(out: &mut Vec<u8>, mut n: u64) {
    let mut buffer = [0u8; 20];
    let mut at = buffer.len();
    loop {
        at -= 1;
        buffer[at] = b'0' + (n % 10) as u8;
        n /= 10;
        if n == 0 {
            break;
        }
    }
    out.extend_from_slice(&buffer[at..]);
}

fn digits(mut m: u64, buffer: &mut [u8]) {
    for d in buffer.iter_mut().rev() {
        *d = b'0' + (m % 10) as u8;
        m /= 10;
    }
}

/// The two-digit strings `00` to `99`, in order.
const PAIRS: [u8; 200] = {
    let mut pairs = [0u8; 200];
    let mut k = 0;
    while k < 100 {
        pairs[2 * k] = b'0' + (k / 10) as u8;
        pairs[2 * k + 1] = b'0' + (k % 10) as u8;
        k += 1;
    }
    pairs
};

/// The four digits of `x < 10^4` into `out`.
fn four_digits(x: u32, out: &mut [u8]) {
    let (a, b) = ((x / 100) as usize, (x % 100) as usize);
    out[..2].copy_from_slice(&PAIRS[2 * a..2 * a + 2]);
    out[2..4].copy_from_slice(&PAIRS[2 * b..2 * b + 2]);
}

/// The 13 digits of `m < 10^13` ([`digits`] by pairs: four divisions where it takes thirteen,
/// each waiting on the last).
fn thirteen_digits(m: u64, out: &mut [u8; 13]) {
    let (high, low) = ((m / 100_000_000) as u32, (m % 100_000_000) as u32);
    out[0] = b'0' + (high / 10_000) as u8;
    four_digits(high % 10_000, &mut out[1..5]);
    four_digits(low / 10_000, &mut out[5..9]);
    four_digits(low % 10_000, &mut out[9..13]);
}

/// `|v|` as `m 10^(exponent - 12)`, `m` of exactly 13 digits, as `{:.12e}` rounds it; `None`
/// where the standard formatter must decide.
fn scientific_parts(v: f64) -> Option<(u64, i32)> {
    if !v.is_normal() {
        return None;
    }
    let a = v.abs();
    let mut exponent = decimal_exponent(a);
    for _ in 0..3 {
        let m = scaled(a, 12 - exponent).and_then(|(s, bound)| certain_round(s, bound))?;
        if m >= 10_000_000_000_000 {
            exponent += 1;
            continue;
        }
        if m < 1_000_000_000_000 {
            exponent -= 1;
            continue;
        }
        return Some((m, exponent));
    }
    None
}

/// Appends `v` as `format!("{v:.12e}")` does.
pub fn write_scientific(out: &mut Vec<u8>, v: f64) {
    if let Some((m, exponent)) = scientific_parts(v) {
        // `-d.dddddddddddde-ddd` at most, composed on the stack and appended once
        let mut text = [0u8; 20];
        let mut mantissa = [0u8; 13];
        thirteen_digits(m, &mut mantissa);
        let mut at = usize::from(v < 0.0);
        text[0] = b'-';
        text[at] = mantissa[0];
        text[at + 1] = b'.';
        text[at + 2..at + 14].copy_from_slice(&mantissa[1..]);
        text[at + 14] = b'e';
        text[at + 15] = b'-';
        at += 15 + usize::from(exponent < 0);
        // a normal value's decimal exponent has at most three digits
        let e = exponent.unsigned_abs();
        if e >= 100 {
            text[at] = b'0' + (e / 100) as u8;
            at += 1;
        }
        if e >= 10 {
            text[at] = b'0' + (e / 10 % 10) as u8;
            at += 1;
        }
        text[at] = b'0' + (e % 10) as u8;
        out.extend_from_slice(&text[..at + 1]);
        return;
    }
    let _ = write!(out, "{v:.12e}");
}

/// `sign m 10^k` correctly rounded, when one IEEE operation on exact operands gives it (`m`
/// below 2^53, `|k| <= 22`: Clinger's fast path); `None` otherwise.
fn exact_decimal(negative: bool, m: u64, k: i32) -> Option<f64> {
    if m >= 1 << 53 || k.unsigned_abs() > 22 {
        return None;
    }
    let p = POWERS[k.unsigned_abs() as usize];
    let magnitude = if k >= 0 { m as f64 * p } else { m as f64 / p };
    Some(if negative { -magnitude } else { magnitude })
}

/// The value a reader gets back from `v` written by [`write_scientific`]: bit for bit
/// `format!("{v:.12e}").parse()`, without the text where the fast path allows.
pub fn round_scientific(v: f64) -> f64 {
    scientific_parts(v)
        .and_then(|(m, exponent)| exact_decimal(v < 0.0, m, exponent - 12))
        .unwrap_or_else(|| format!("{v:.12e}").parse().unwrap_or(v))
}

/// The value a reader gets back from `v` written by [`write_fixed9`]: bit for bit
/// `format!("{v:.9}").parse()`.
pub fn round_fixed9(v: f64) -> f64 {
    fixed9_parts(v).and_then(|q| exact_decimal(v < 0.0, q, -9)).unwrap_or_else(|| format!("{v:.9}").parse().unwrap_or(v))
}

/// `|v| 10^9` rounded as `{:.9}` rounds it, when positive; `None` where the standard formatter
/// must decide.
fn fixed9_parts(v: f64) -> Option<u64> {
    if !v.is_normal() {
        return None;
    }
    scaled(v.abs(), 9).and_then(|(s, bound)| certain_round(s, bound)).filter(|&q| q > 0)
}

/// Appends `v` as `format!("{v:.9}")` does.
pub fn write_fixed9(out: &mut Vec<u8>, v: f64) {
    if let Some(q) = fixed9_parts(v) {
        if v < 0.0 {
            out.push(b'-');
        }
        push_integer(out, q / 1_000_000_000);
        out.push(b'.');
        let mut buffer = [0u8; 9];
        digits(q % 1_000_000_000, &mut buffer);
        out.extend_from_slice(&buffer);
        return;
    }
    let _ = write!(out, "{v:.9}");
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_chacha::ChaCha8Rng;
    use rand_core::{Rng, SeedableRng};

    fn check(v: f64) {
        let (mut a, mut b) = (Vec::new(), Vec::new());
        write_scientific(&mut a, v);
        write_fixed9(&mut b, v);
        assert_eq!(String::from_utf8(a).unwrap(), format!("{v:.12e}"), "{v:e}");
        assert_eq!(String::from_utf8(b).unwrap(), format!("{v:.9}"), "{v:e}");
        // what a reader gets back, without the text
        let back = |text: String| text.parse::<f64>().unwrap();
        if !v.is_nan() {
            assert_eq!(round_scientific(v).to_bits(), back(format!("{v:.12e}")).to_bits(), "{v:e}");
            assert_eq!(round_fixed9(v).to_bits(), back(format!("{v:.9}")).to_bits(), "{v:e}");
        } else {
            assert!(round_scientific(v).is_nan() && round_fixed9(v).is_nan());
        }
    }

    /// Byte for byte the standard formatter's output, over random magnitudes from 1e-40 to 1e40,
    /// random bit patterns, and the edges: zero of both signs, subnormals, infinities, NaN,
    /// powers of ten and values that round up to one.
    #[test]
    fn matches_the_standard_formatter() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..150_000 {
            let unit = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
            let exponent = (rng.next_u64() % 81) as i32 - 40;
            let sign = if rng.next_u64() % 2 == 0 { 1.0 } else { -1.0 };
            check(sign * (1.0 + 9.0 * unit) * 10f64.powi(exponent));
            check(f64::from_bits(rng.next_u64()));
        }
        // times on a 512 Hz grid and distances, as written
        for k in 0..100_000 {
            check(k as f64 / 512.0);
            check(k as f64 * 0.019_531_25 + 1234.5);
        }
        for v in [0.0, -0.0, 5e-324, -2.2e-308, f64::INFINITY, f64::NEG_INFINITY, f64::NAN, f64::MAX, f64::MIN_POSITIVE] {
            check(v);
        }
        for k in -30..30 {
            let p = 10f64.powi(k);
            for v in [p, -p, p * (1.0 - 1e-15), p * 0.99999999999995, p * 0.999999999999949, 0.5e-9 * p, 1.5e-9] {
                check(v);
            }
        }
    }
}
