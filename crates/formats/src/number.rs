//! Numbers as text, both ways, at CSV speed: [`parse_f64`] (correctly rounded, the grammar of
//! `str::parse::<f64>`, on bytes) and [`fmt_f64`]/[`write_f64`] (the shortest text that reads
//! back to the same `f64`).
//!
//! The shortest digits come from `zmij` (Schubfach), parsing from `fast-float2`
//! (Eisel–Lemire with a correct fallback); both were picked by measurement
//! (`docs/benchmarks.md`). The layout of the digits is gyrofree's own and identical to the
//! standard library's: `format!("{x}")` for `x = 0` and `1e-4 ≤ |x| < 1e15`, `format!("{x:e}")`
//! otherwise (a property test checks the bytes against the standard library).

/// Parses a number from its bytes with the grammar of `str::parse::<f64>` (`inf` and `NaN`
/// included: the caller decides about finiteness); `None` when the bytes are not a number.
#[inline]
pub fn parse_f64(bytes: &[u8]) -> Option<f64> {
    fast_float2::parse::<f64, _>(bytes).ok()
}

/// Formats a number in the shortest text that parses back to the same `f64`: plain decimal for
/// `0` and magnitudes in `[1e-4, 1e15)`, exponent form otherwise (`inf`, `-inf`, `NaN` as the
/// standard library writes them).
pub fn fmt_f64(x: f64) -> String {
    let mut out = Vec::with_capacity(24);
    write_f64(&mut out, x);
    String::from_utf8(out).expect("the digits are ASCII")
}

/// Appends [`fmt_f64`]`(x)` to `out` without allocating (beyond `out`'s growth).
#[inline]
pub fn write_f64(out: &mut Vec<u8>, x: f64) {
    if !x.is_finite() || x == 0.0 {
        out.extend_from_slice(match x {
            _ if x.is_nan() => b"NaN",
            f64::INFINITY => b"inf",
            f64::NEG_INFINITY => b"-inf",
            _ if x.is_sign_negative() => b"-0",
            _ => b"0",
        });
        return;
    }
    let a = x.abs();
    let mut buf = zmij::Buffer::new();
    let s = buf.format_finite(x).as_bytes();
    // Fast paths: where zmij already chose the standard library's form and digits, its text
    // is the standard library's up to ".0" after an integer. The digits are the same unless
    // the exact value is a midpoint between two shortest candidates (`write_general`), and the
    // form is the same in the plain range (zmij writes every number whose leading digit is at
    // 10^-5 … 10^15 in plain notation, its `FIXED_DEC_EXP`) and below 10^-5 with a negative
    // exponent (`{:e}` and zmij both write `d.ddde-n`). The property tests against the
    // standard library guard both against a change of zmij.
    let j_mid = midpoint_exponent(a);
    let far = j_mid < lowest_last_digit(a);
    if (1e-4..1e15).contains(&a) {
        debug_assert!(
            !s.contains(&b'e'),
            "zmij wrote an exponent in the plain range"
        );
        let body = s.strip_suffix(b".0").unwrap_or(s);
        // In plain notation the last digit of the text is at `10^-f` (`f` fraction digits).
        if far || {
            let fraction = body
                .iter()
                .rposition(|&c| c == b'.')
                .map_or(0, |d| body.len() - d - 1);
            j_mid != -(fraction as i32)
        } {
            push_short(out, body);
            return;
        }
    } else if far && a < 1e-4 && negative_exponent(s) {
        push_short(out, s);
        return;
    }
    write_general(out, x, s);
}

/// `j_mid = e + tz(m) + 1` for the positive finite `a = m·2^e`: a midpoint `(d + ½)·10^j`
/// of two shortest decimal candidates needs `j = j_mid` (see [`is_midpoint_above`]).
#[inline]
fn midpoint_exponent(a: f64) -> i32 {
    let (m, e) = mantissa_exponent(a);
    e + m.trailing_zeros() as i32 + 1
}

/// A lower bound on the place `j` of the last digit of any shortest text of the positive
/// finite `a = m·2^e`: with at most 17 digits, `j ≥ k − 16` where `k ≥ ⌊log₁₀ a⌋` is the place
/// of the leading digit (the shortest text lies in `a`'s rounding interval and takes the
/// power of ten there if there is one, so it never drops below `a`'s own leading place), and
/// `⌊log₁₀ a⌋ ≥ ⌊(e + 52)·log₁₀ 2⌋` for a normal number (`m ≥ 2^52`). A subnormal
/// (`e = −1074`, `tz(m) ≤ 51`) has `j_mid ≤ −1022`, below this bound (−326) too.
#[inline]
fn lowest_last_digit(a: f64) -> i32 {
    let (_, e) = mantissa_exponent(a);
    // ⌊n·log₁₀ 2⌋ as (n·78913) >> 18, the usual integer form (78913/2^18 is log₁₀ 2 to
    // 3·10⁻⁸, so for |n| ≤ 1022 it is off by at most one): one more place of slack for that.
    (((e + 52) * 78913) >> 18) - 18
}

/// Whether zmij's text `s` ends in an exponent with a minus sign (`…e-7`, `…e-123`).
#[inline]
fn negative_exponent(s: &[u8]) -> bool {
    let n = s.len();
    (2..=4).any(|k| n > k && s[n - k - 1] == b'e' && s[n - k] == b'-')
}

/// Appends `s` (at most 24 bytes, zmij's buffer) by a few fixed-size copies: a call of the
/// general `memcpy` for a dozen bytes costs more than the copy.
#[inline]
fn push_short(out: &mut Vec<u8>, s: &[u8]) {
    let n = s.len();
    debug_assert!(n <= 24);
    let start = out.len();
    out.extend_from_slice(&[0u8; 24]);
    let dst = &mut out[start..start + 24];
    if n >= 16 {
        dst[..16].copy_from_slice(&s[..16]);
        dst[n - 16..n].copy_from_slice(&s[n - 16..]);
    } else if n >= 8 {
        dst[..8].copy_from_slice(&s[..8]);
        dst[n - 8..n].copy_from_slice(&s[n - 8..]);
    } else if n >= 4 {
        dst[..4].copy_from_slice(&s[..4]);
        dst[n - 4..n].copy_from_slice(&s[n - 4..]);
    } else {
        dst[..n].copy_from_slice(s);
    }
    out.truncate(start + n);
}

/// `(m, e)` with `x = m·2^e` for a positive finite `x`.
#[inline]
fn mantissa_exponent(x: f64) -> (u64, i32) {
    let bits = x.to_bits();
    let exp = ((bits >> 52) & 0x7ff) as i32;
    let frac = bits & ((1 << 52) - 1);
    if exp == 0 {
        (frac, -1074)
    } else {
        (frac | 1 << 52, exp - 1075)
    }
}

/// The general layout from zmij's text `s` of `x` (either form): digits, midpoint rule, then
/// the standard library's form for the magnitude.
fn write_general(out: &mut Vec<u8>, x: f64, s: &[u8]) {
    if x.is_sign_negative() {
        out.push(b'-');
    }
    let a = x.abs();
    let text = std::str::from_utf8(s).expect("zmij writes ASCII");
    let (mut digits, mut point) = Digits::of(text.trim_start_matches('-'));
    // Where two shortest candidates are equally near (the exact value is a midpoint), `zmij`
    // takes the even one and the standard library the upper one: take the upper one too, so
    // the bytes are the standard library's.
    let d = digits.bytes[..digits.len]
        .iter()
        .fold(0u64, |acc, &c| acc * 10 + u64::from(c - b'0'));
    if digits.len <= 19 && is_midpoint_above(a, d, point - digits.len as i32) {
        point += digits.increment();
    }
    let digits = &digits.bytes[..digits.len];
    if (1e-4..1e15).contains(&a) {
        // Plain decimal: the value is 0.d₁d₂…dₙ × 10^point.
        let n = digits.len() as i32;
        if point <= 0 {
            out.extend_from_slice(b"0.");
            out.extend(std::iter::repeat_n(b'0', (-point) as usize));
            out.extend_from_slice(digits);
        } else if point < n {
            out.extend_from_slice(&digits[..point as usize]);
            out.push(b'.');
            out.extend_from_slice(&digits[point as usize..]);
        } else {
            out.extend_from_slice(digits);
            out.extend(std::iter::repeat_n(b'0', (point - n) as usize));
        }
    } else {
        // Exponent form: d₁.d₂…dₙ e(point − 1).
        out.push(digits[0]);
        if digits.len() > 1 {
            out.push(b'.');
            out.extend_from_slice(&digits[1..]);
        }
        out.push(b'e');
        let mut e = point - 1;
        if e < 0 {
            out.push(b'-');
            e = -e;
        }
        let mut tmp = [0u8; 4];
        let mut k = tmp.len();
        loop {
            k -= 1;
            tmp[k] = b'0' + (e % 10) as u8;
            e /= 10;
            if e == 0 {
                break;
            }
        }
        out.extend_from_slice(&tmp[k..]);
    }
}

/// Whether the positive finite `x` is exactly `(d + ½)·10^j`: the midpoint between the
/// decimal candidates `d·10^j` and `(d + 1)·10^j`. With `x = m·2^e`, the equation is
/// `m·2^e = (2d + 1)·5^j·2^(j−1)`: the odd parts and the powers of two must agree.
fn is_midpoint_above(x: f64, d: u64, j: i32) -> bool {
    let (m, e) = mantissa_exponent(x);
    let z = m.trailing_zeros() as i32;
    if e + z != j - 1 {
        return false;
    }
    let odd_x = u128::from(m >> z);
    let odd_mid = 2 * u128::from(d) + 1;
    let pow5 = |n: i32| (0..n).try_fold(1u128, |p, _| p.checked_mul(5));
    if j >= 0 {
        pow5(j).and_then(|p| odd_mid.checked_mul(p)) == Some(odd_x)
    } else {
        pow5(-j).and_then(|p| odd_x.checked_mul(p)) == Some(odd_mid)
    }
}

/// The significant digits of a positive number, without leading or trailing zeros.
struct Digits {
    bytes: [u8; 24],
    len: usize,
}

impl Digits {
    /// Adds one in the last place; returns 1 when that carried into a new leading digit (the
    /// decimal point then moves one place right).
    fn increment(&mut self) -> i32 {
        let mut k = self.len;
        while k > 0 && self.bytes[k - 1] == b'9' {
            k -= 1;
        }
        if k == 0 {
            self.bytes[0] = b'1';
            self.len = 1;
            return 1;
        }
        self.bytes[k - 1] += 1;
        self.len = k;
        0
    }

    /// Reads the digits and the decimal point position `p` (value = 0.d₁d₂… × 10^p) from the
    /// text of a positive finite number in either form (`123.45`, `0.0012`, `1.5e-7`,
    /// `1e+20`), as `zmij` writes it.
    fn of(text: &str) -> (Self, i32) {
        let s = text.as_bytes();
        let mut d = Self {
            bytes: [0; 24],
            len: 0,
        };
        let mut point = 0i32;
        let mut seen_point = false;
        let mut i = 0;
        while i < s.len() {
            match s[i] {
                b'.' => seen_point = true,
                b'e' | b'E' => break,
                c => {
                    if d.len == 0 && c == b'0' {
                        // A leading zero: shifts the point when after it.
                        if seen_point {
                            point -= 1;
                        }
                    } else {
                        d.bytes[d.len] = c;
                        d.len += 1;
                        if !seen_point {
                            point += 1;
                        }
                    }
                }
            }
            i += 1;
        }
        if i < s.len() {
            let mut exp = 0i32;
            let mut negative = false;
            for &c in &s[i + 1..] {
                match c {
                    b'-' => negative = true,
                    b'+' => {}
                    c => exp = exp * 10 + i32::from(c - b'0'),
                }
            }
            point += if negative { -exp } else { exp };
        }
        while d.len > 1 && d.bytes[d.len - 1] == b'0' {
            d.len -= 1;
        }
        (d, point)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn std_fmt(x: f64) -> String {
        let a = x.abs();
        if x == 0.0 || (1e-4..1e15).contains(&a) {
            format!("{x}")
        } else {
            format!("{x:e}")
        }
    }

    #[test]
    fn edges_match_the_standard_library() {
        for x in [
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.3,
            1e-4,
            9.999999999999999e-5,
            1e15,
            999999999999999.9,
            1e16,
            1e20,
            123456.0,
            1.5e-5,
            5e-324,
            -5e-324,
            f64::MAX,
            f64::MIN_POSITIVE,
            1.0 / 3.0,
            100.0,
            0.001,
            12.5,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ] {
            assert_eq!(fmt_f64(x), std_fmt(x), "{x:?}");
        }
    }

    #[test]
    fn ten_thousands_of_bit_patterns_and_every_midpoint_match() {
        // Deterministic: a fixed xorshift stream over all exponents, plus values near 2^k
        // and the midpoint cases (about 0.1 % of random patterns) it contains.
        let mut s = 0x1234_5678_9abc_def1u64;
        for _ in 0..200_000 {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            let x = f64::from_bits(s);
            assert_eq!(fmt_f64(x), std_fmt(x), "{:#x}", s);
        }
        for k in -1074..1024 {
            let x = 2f64.powi(k);
            for y in [x, x.next_up(), x.next_down()] {
                assert_eq!(fmt_f64(y), std_fmt(y), "{y:e}");
            }
        }
        // A midpoint: 21434109981085.5625 has two 17-digit candidates.
        let midpoint = 21434109981085.5 + 0.0625; // exact: 49 significant bits
        assert_eq!(fmt_f64(midpoint), "21434109981085.563");
    }

    #[test]
    fn mantissas_with_trailing_zeros_and_short_decimals_match() {
        // The fast paths decide "no midpoint" from the trailing zeros of the mantissa: every
        // exponent with 0 … 52 trailing zeros (few significant bits: the values most likely
        // to be midpoints or exact short decimals), and short decimals of every magnitude.
        let mut s = 0x0dd_ba11_cafe_f00du64;
        for biased in 1..2047u64 {
            for tz in 0..=52u32 {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                let frac = ((s | 1) << tz) & ((1 << 52) - 1);
                let x = f64::from_bits(biased << 52 | frac);
                assert_eq!(fmt_f64(x), std_fmt(x), "{x:e}");
                assert_eq!(fmt_f64(-x), std_fmt(-x), "{x:e}");
            }
        }
        for k in -330..310 {
            for d in [1u32, 2, 5, 12, 25, 125, 999, 4096, 123_456_789] {
                let x: f64 = format!("{d}e{k}").parse().expect("a number");
                assert_eq!(fmt_f64(x), std_fmt(x), "{d}e{k}");
            }
        }
    }

    proptest::proptest! {
        #[test]
        fn same_bytes_as_the_standard_library(bits in proptest::prelude::any::<u64>()) {
            let x = f64::from_bits(bits);
            proptest::prop_assert_eq!(fmt_f64(x), std_fmt(x));
        }

        #[test]
        fn same_bytes_on_moderate_values(x in -1e6..1e6f64, k in -30i32..30) {
            let x = x * 10f64.powi(k);
            proptest::prop_assert_eq!(fmt_f64(x), std_fmt(x));
        }

        #[test]
        fn parse_agrees_with_the_standard_library(s in "[-+]?[0-9]{0,20}(\\.[0-9]{0,20})?([eE][-+]?[0-9]{0,4})?|[-+]?(inf|nan|infinity|NaN|[.e+-]{1,3})") {
            let a = s.parse::<f64>().ok();
            let b = parse_f64(s.as_bytes());
            match (a, b) {
                (Some(a), Some(b)) => proptest::prop_assert!(a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())),
                (None, None) => {}
                _ => proptest::prop_assert!(false, "{s:?}: std {a:?}, ours {b:?}"),
            }
        }
    }
}
