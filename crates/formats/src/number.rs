//! Numbers as text, both ways, at CSV speed: [`parse_f64`] (correctly rounded, the grammar of
//! `str::parse::<f64>`, on bytes) and [`fmt_f64`]/[`write_f64`] (the shortest text that reads
//! back to the same `f64`).
//!
//! The shortest digits come from `zmij` (Schubfach). A plain decimal of at most 19 digits
//! (what a data file holds) is parsed here, with one correctly rounded step from its digits
//! (Clinger's exact quotient or Eisel–Lemire, [`parse_partial`]); anything else goes to
//! `fast-float2` (Eisel–Lemire with a big-integer fallback), whose results these are bit for
//! bit. All were picked by measurement (`docs/benchmarks.md`). The layout of the digits is gyrofree's own and identical to the
//! standard library's: `format!("{x}")` for `x = 0` and `1e-4 ≤ |x| < 1e15`, `format!("{x:e}")`
//! otherwise (a property test checks the bytes against the standard library).

/// Parses a number from its bytes with the grammar of `str::parse::<f64>` (`inf` and `NaN`
/// included: the caller decides about finiteness); `None` when the bytes are not a number.
#[inline]
pub fn parse_f64(bytes: &[u8]) -> Option<f64> {
    match parse_plain(bytes) {
        Some((x, n)) if n == bytes.len() => Some(x),
        _ => fast_float2::parse::<f64, _>(bytes).ok(),
    }
}

/// Parses the number at the start of `bytes` like `fast_float2::parse_partial` (the grammar of
/// `str::parse::<f64>`, `inf` and `NaN` included): the value and the bytes it took, `None`
/// when `bytes` does not start with a number.
///
/// A plain decimal (`[+-]digits[.digits]`, at most 19 digits, no exponent) is read here: its
/// digits eight at a time into an integer `w`, then `w·10^-f` rounded once, either exactly in
/// `f64` (Clinger: `w < 2^53` and `f ≤ 22`, both factors exact) or by Eisel–Lemire on
/// [`ParseTable`]'s 128-bit powers of five. Anything else (an exponent, more digits, a case
/// Eisel–Lemire cannot settle) goes to `fast_float2`, so the result is always its result.
#[inline]
pub(crate) fn parse_partial(bytes: &[u8]) -> Option<(f64, usize)> {
    match parse_plain(bytes) {
        Some(r) => Some(r),
        None => fast_float2::parse_partial::<f64, _>(bytes).ok(),
    }
}

/// Most digits of a plain decimal read by [`parse_plain`]: `w < 10^19 < 2^64`.
const PLAIN_DIGITS: usize = 19;

/// Whether the eight bytes of `v` (little-endian) are all ASCII digits.
#[inline]
fn is_8digits(v: u64) -> bool {
    let a = v.wrapping_add(0x4646_4646_4646_4646);
    let b = v.wrapping_sub(0x3030_3030_3030_3030);
    (a | b) & 0x8080_8080_8080_8080 == 0
}

/// The value of eight ASCII digits (the first in the lowest byte of `v`): pairs, then
/// quadruples, then the whole, each a multiply-add of neighbouring lanes.
#[inline]
fn parse_8digits(v: u64) -> u64 {
    let v = v - 0x3030_3030_3030_3030;
    let v = (v * 10) + (v >> 8); // lanes 10a + b (even bytes valid)
    let v1 = (v & 0x0000_00FF_0000_00FF).wrapping_mul(0x000F_4240_0000_0064);
    let v2 = ((v >> 16) & 0x0000_00FF_0000_00FF).wrapping_mul(0x0000_2710_0000_0001);
    u64::from((v1.wrapping_add(v2) >> 32) as u32)
}

/// Reads decimal digits from `s[i..]` into `w`: eight at a time while eight bytes are left
/// and all digits, then one by one. Returns the index after the last digit.
#[inline]
fn read_digits(s: &[u8], mut i: usize, w: &mut u64) -> usize {
    while let Some(chunk) = s.get(i..i + 8) {
        let v = u64::from_le_bytes(chunk.try_into().expect("eight bytes"));
        if !is_8digits(v) {
            break;
        }
        *w = w.wrapping_mul(100_000_000).wrapping_add(parse_8digits(v));
        i += 8;
    }
    while let Some(&c) = s.get(i) {
        let d = c.wrapping_sub(b'0');
        if d > 9 {
            break;
        }
        *w = w.wrapping_mul(10).wrapping_add(u64::from(d));
        i += 1;
    }
    i
}

/// The fast road of [`parse_partial`]; `None` when it does not apply (not a failure).
#[inline]
fn parse_plain(s: &[u8]) -> Option<(f64, usize)> {
    let neg = s.first() == Some(&b'-');
    let start = usize::from(matches!(s.first(), Some(b'-' | b'+')));
    let mut w = 0u64;
    // The integer part one digit at a time (it is short in a data file), the fraction
    // eight at a time.
    let mut int_end = start;
    while let Some(&c) = s.get(int_end) {
        let d = c.wrapping_sub(b'0');
        if d > 9 {
            break;
        }
        w = w.wrapping_mul(10).wrapping_add(u64::from(d));
        int_end += 1;
    }
    let mut end = int_end;
    let mut fraction = 0;
    if s.get(end) == Some(&b'.') {
        end = read_digits(s, end + 1, &mut w);
        fraction = end - int_end - 1;
    }
    let digits = int_end - start + fraction;
    if digits == 0 || digits > PLAIN_DIGITS || matches!(s.get(end), Some(b'e' | b'E')) {
        return None;
    }
    let a = if w == 0 {
        0.0
    } else if w < 1 << 53 && fraction <= 22 {
        // Clinger: both exact, one rounding.
        w as f64 / POW10_EXACT[fraction]
    } else {
        eisel_lemire(w, -(fraction as i32))?
    };
    Some((if neg { -a } else { a }, end))
}

/// `10^k` for `k ≤ 22`, exact in `f64`.
static POW10_EXACT: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// The 128-bit powers of five of Eisel–Lemire for `5^q`, `q = -27 … 0`, as `fast_float2`
/// tabulates them: the significand of `5^q` normalised to `[2^127, 2^128)`, for `q < 0`
/// rounded up (`⌊2^(127+b)/5^-q⌋ + 1` with `2^(b−1) < 5^-q < 2^b`), exact for `q = 0`.
struct ParseTable;

/// [`ParseTable`]'s entries, `5^0 … 5^-27`.
static PARSE_TABLE: [u128; 28] = parse_table();

impl ParseTable {
    const MIN_Q: i32 = -27;

    /// `(high word, low word)` of the entry for `5^q`, `MIN_Q ≤ q ≤ 0`.
    #[inline]
    fn get(q: i32) -> (u64, u64) {
        let e = PARSE_TABLE[(-q) as usize];
        ((e >> 64) as u64, e as u64)
    }
}

/// `w·10^q` correctly rounded for `w ≠ 0`, `−27 ≤ q ≤ 0` (Eisel & Lemire, "Number parsing at
/// a gigabyte per second", as `fast_float2::binary::compute_float` computes it for `f64`);
/// `None` where the 128-bit product cannot settle the rounding (the caller then asks
/// `fast_float2`, which settles it with big integers). In this range the result is a normal
/// number: `10^-27 ≤ w·10^q < 2^64`.
#[inline]
fn eisel_lemire(w: u64, q: i32) -> Option<f64> {
    if q < ParseTable::MIN_Q {
        return None;
    }
    let lz = w.leading_zeros();
    let w = w << lz;
    let (hi5, lo5) = ParseTable::get(q);
    // The top 128 bits of w·5^q: the high word's product, and the low word's when the bits
    // below the 55 kept ones are all ones (a carry could reach them).
    let r = u128::from(w) * u128::from(hi5);
    let (mut lo, mut hi) = (r as u64, (r >> 64) as u64);
    const MASK: u64 = u64::MAX >> 55;
    if hi & MASK == MASK {
        let second = ((u128::from(w) * u128::from(lo5)) >> 64) as u64;
        lo = lo.wrapping_add(second);
        if second > lo {
            hi += 1;
        }
    }
    // `lo == u64::MAX` (still ambiguous) is settled for −27 ≤ q ≤ 55 (the table is exact
    // enough there), so no fall-back is needed on that account in this range.
    let upper = (hi >> 63) as i32;
    let mut mantissa = hi >> (upper + 64 - 52 - 3);
    // ⌊q·log₂ 10⌋ + 63 as fast_float2's `power`, biased by 1023.
    let mut power2 = ((q.wrapping_mul(152_170 + 65_536) >> 16) + 63) + upper - lz as i32 + 1023;
    if power2 <= 0 {
        return None;
    }
    // An exact halfway case (round to even instead of up) is possible only for −4 ≤ q ≤ 23.
    if lo <= 1 && q >= -4 && mantissa & 3 == 1 && (mantissa << (upper + 64 - 52 - 3)) == hi {
        mantissa &= !1;
    }
    mantissa += mantissa & 1;
    mantissa >>= 1;
    if mantissa >= 2 << 52 {
        mantissa = 1 << 52;
        power2 += 1;
    }
    mantissa &= !(1 << 52);
    Some(f64::from_bits(mantissa | (power2 as u64) << 52))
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
    // Zero, infinite or NaN, in one test of the bits without the sign: zero wraps around to
    // the top, and the others have every exponent bit set.
    if (x.to_bits() << 1).wrapping_sub(1) >= (0x7ff << 53) - 1 {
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

/// Limbs of the big integer of [`parse_table`] (little-endian, 64 bits each).
const LIMBS: usize = 4;

/// The top 128 bits of the big integer `x` (not zero), rounded down.
const fn top128(x: &[u64; LIMBS]) -> u128 {
    let mut i = LIMBS - 1;
    while x[i] == 0 {
        i -= 1;
    }
    let lz = x[i].leading_zeros();
    let l2 = x[i] as u128;
    let l1 = if i >= 1 { x[i - 1] as u128 } else { 0 };
    let l0 = if i >= 2 { x[i - 2] as u128 } else { 0 };
    let top = (l2 << 64) | l1;
    if lz == 0 {
        top
    } else {
        (top << lz) | (l0 >> (64 - lz))
    }
}

/// [`ParseTable`] computed at compile time: `⌊2^255 / 5^j⌋` by repeated exact division by
/// five (`⌊⌊a/b⌋/c⌋ = ⌊a/(bc)⌋`; at least 192 bits remain down to `5^27`), its top 128 bits
/// (the rounded-down significand of `5^-j`) plus one.
const fn parse_table() -> [u128; 28] {
    let mut table = [0u128; 28];
    table[0] = 1 << 127;
    let mut x = [0u64; LIMBS];
    x[LIMBS - 1] = 1 << 63;
    let mut j = 1;
    while j < 28 {
        let mut rem = 0u128;
        let mut i = LIMBS;
        while i > 0 {
            i -= 1;
            let cur = (rem << 64) | x[i] as u128;
            x[i] = (cur / 5) as u64;
            rem = cur % 5;
        }
        table[j] = top128(&x) + 1;
        j += 1;
    }
    table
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

    /// `⌊2^s / d⌋` for `d < 2^63`, when it is below `2^128`, by long division one bit at a time
    /// (independent of the table's limb arithmetic).
    fn floor_pow2_div(s: u32, d: u64) -> u128 {
        let (mut q, mut r) = (0u128, 0u128);
        for bit in (0..=s).rev() {
            r = 2 * r + u128::from(bit == s);
            q <<= 1;
            if r >= u128::from(d) {
                r -= u128::from(d);
                q |= 1;
            }
        }
        q
    }

    #[test]
    fn parse_table_is_fast_float2s() {
        // 5^-j rounded up: ⌊2^(L+127)/5^j⌋ + 1 with 2^(L−1) < 5^j < 2^L (long division, a
        // route independent of the table's limbs), for every j of the table.
        let mut p = 1u64;
        for j in 1..=27 {
            p *= 5;
            let l = 64 - p.leading_zeros();
            let expect = floor_pow2_div(l + 127, p) + 1;
            let (hi, lo) = ParseTable::get(-j);
            assert_eq!((u128::from(hi) << 64) | u128::from(lo), expect, "5^-{j}");
        }
        assert_eq!(ParseTable::get(0), (1 << 63, 0));
        // Three entries as fast_float2's table lists them.
        assert_eq!(
            ParseTable::get(-1),
            (0xcccc_cccc_cccc_cccc, 0xcccc_cccc_cccc_cccd)
        );
        assert_eq!(
            ParseTable::get(-2),
            (0xa3d7_0a3d_70a3_d70a, 0x3d70_a3d7_0a3d_70a4)
        );
        assert_eq!(
            ParseTable::get(-27),
            (0x9e74_d1b7_91e0_7e48, 0x775e_a264_cf55_347e)
        );
    }

    fn std_parse(s: &str) -> Option<f64> {
        s.parse().ok()
    }

    fn same(a: Option<f64>, b: Option<f64>) -> bool {
        match (a, b) {
            (Some(a), Some(b)) => a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()),
            (None, None) => true,
            _ => false,
        }
    }

    #[test]
    fn plain_decimals_of_every_length_and_point_parse_as_the_standard_library() {
        // Deterministic: 1 … 20 digits (20 leaves the fast road), the point anywhere or
        // absent, leading zeros, both signs, and the text followed by a comma or an exponent
        // for the partial parse.
        let mut s = 0x0123_4567_89ab_cdefu64;
        for round in 0..60_000 {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            let n = (round % 20) + 1;
            let mut digits: String = (0..n)
                .map(|k| char::from(b'0' + ((s >> (3 * k)) % 10) as u8))
                .collect();
            if round % 7 == 0 {
                digits.insert_str(0, "000");
            }
            let point = (s >> 60) as usize % (digits.len() + 2);
            let mut text = digits.clone();
            if point <= digits.len() {
                text.insert(point, '.');
            }
            if s & 1 == 1 {
                text.insert(0, '-');
            } else if s & 2 == 2 {
                text.insert(0, '+');
            }
            assert!(same(parse_f64(text.as_bytes()), std_parse(&text)), "{text}");
            for tail in [",1.5", "e3", "E-2", " ", "x"] {
                let t = format!("{text}{tail}");
                let ours = parse_partial(t.as_bytes());
                let theirs = fast_float2::parse_partial::<f64, _>(t.as_bytes()).ok();
                assert_eq!(
                    ours.map(|(x, n)| (x.to_bits(), n)),
                    theirs.map(|(x, n)| (x.to_bits(), n)),
                    "{t}"
                );
            }
        }
    }

    #[test]
    fn halfway_decimals_round_to_even() {
        // Exact midpoints m = (2c + 1)·2^(e−1) between neighbouring doubles, written in full
        // (at most 19 digits: integers below 10^19 and up to three fraction digits near
        // 2^50 … 2^53): the one rounding must go to the even neighbour, as the standard
        // library's does.
        let mut s = 0x5eed_f00d_dead_beefu64;
        for _ in 0..20_000 {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            let c = (1u64 << 52) | (s & ((1 << 52) - 1));
            // Integers: e − 1 ≥ 0, the midpoint below 10^19.
            let e = 1 + (s >> 58) as u32 % 11;
            let m = u128::from(2 * c + 1) << (e - 1);
            if m < 10_000_000_000_000_000_000 {
                let text = m.to_string();
                assert!(same(parse_f64(text.as_bytes()), std_parse(&text)), "{text}");
            }
            // Fractions: e − 1 = −k, m = (2c + 1)·5^k / 10^k.
            for k in 1..=3u32 {
                let scaled = u128::from(2 * c + 1) * 5u128.pow(k);
                let digits = scaled.to_string();
                let (int, frac) = digits.split_at(digits.len() - k as usize);
                let text = format!("{int}.{frac}");
                assert!(same(parse_f64(text.as_bytes()), std_parse(&text)), "{text}");
            }
        }
        assert_eq!(parse_f64(b"9007199254740993"), Some(9007199254740992.0));
        assert_eq!(parse_f64(b"9007199254740995"), Some(9007199254740996.0));
    }

    #[test]
    fn refused_and_special_texts_stay_as_they_were() {
        for t in [
            "",
            "-",
            "+",
            ".",
            "-.",
            "+.",
            "e5",
            ".e1",
            "1e",
            "1e+",
            "--1",
            "1..2",
            "0x10",
            " 1",
            "1 ",
            "1,5",
            "inf",
            "-inf",
            "+infinity",
            "NaN",
            "nan",
            "-NaN",
            "1e400",
            "-1e400",
            "1e-400",
            "0",
            "-0",
            "-0.0",
            "00000000000000000000000001",
            "1.",
            ".5",
            "-.5",
            "123456789012345678901234567890",
            "0.000000000000000000000000000001",
        ] {
            assert!(
                same(
                    parse_f64(t.as_bytes()),
                    fast_float2::parse::<f64, _>(t.as_bytes()).ok()
                ),
                "{t:?}"
            );
        }
        assert_eq!(
            parse_f64(b"-0").map(f64::to_bits),
            Some((-0.0f64).to_bits())
        );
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
        fn partial_parse_agrees_with_fast_float2(s in "[-+]?[0-9]{0,22}(\\.[0-9]{0,22})?([eE][-+]?[0-9]{0,3})?[, x.]?[0-9]{0,3}") {
            let ours = parse_partial(s.as_bytes()).map(|(x, n)| (x.to_bits(), n));
            let theirs = fast_float2::parse_partial::<f64, _>(s.as_bytes()).ok().map(|(x, n)| (x.to_bits(), n));
            proptest::prop_assert_eq!(ours, theirs);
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
