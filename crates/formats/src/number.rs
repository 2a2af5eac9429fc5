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
    let plain = (1e-4..1e15).contains(&a);
    let start = out.len();
    // A midpoint `(d + ½)·10^j` needs `j − 1 = e + tz(m)` (see `is_midpoint_above`), and a
    // shortest text has at most 17 digits, so `−j` is at most 17 + 4 fraction digits in the
    // plain range: for almost every number this settles "no midpoint" from the bits alone.
    let (m, e) = mantissa_exponent(a);
    let j_mid = e + m.trailing_zeros() as i32 + 1;
    // Fast paths: where zmij already chose the standard library's form, its text is the
    // standard library's up to ".0" after an integer and "+" in a positive exponent. In the
    // plain range zmij writes plain decimals.
    if plain {
        let body = s.strip_suffix(b".0").unwrap_or(s);
        let no_midpoint = !(-24..=0).contains(&j_mid) || {
            let fraction = body
                .iter()
                .rposition(|&c| c == b'.')
                .map_or(0, |d| body.len() - d - 1);
            j_mid != -(fraction as i32)
        };
        // zmij writes every number whose leading digit is at 10^-5 … 10^15 in plain notation
        // (its `FIXED_DEC_EXP`), which covers this range: no exponent to look for. (The
        // property test against the standard library guards this against a change of zmij.)
        debug_assert!(
            !body.contains(&b'e'),
            "zmij wrote an exponent in the plain range"
        );
        if no_midpoint {
            out.extend_from_slice(body);
            return;
        }
    } else if let Some(i) = s.iter().position(|&c| c == b'e') {
        let (mantissa, exp) = (&s[..i], &s[i + 1..]);
        let exp = exp.strip_prefix(b"+").unwrap_or(exp);
        let value = exp.iter().fold(0i32, |v, &c| match c {
            b'-' => v,
            c => v * 10 + i32::from(c - b'0'),
        });
        let value = if exp.first() == Some(&b'-') {
            -value
        } else {
            value
        };
        let fraction = mantissa
            .iter()
            .position(|&c| c == b'.')
            .map_or(0, |d| mantissa.len() - d - 1);
        if j_mid != value - fraction as i32 {
            out.extend_from_slice(mantissa);
            out.push(b'e');
            out.extend_from_slice(exp);
            return;
        }
    }
    out.truncate(start);
    write_general(out, x, s);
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
