//! Numbers formatted for a reader: as many significant digits as the interval supports,
//! scientific notation for small and large magnitudes (so 7e-7 never shows as `0.00000`).

/// The decimal exponent of `v`'s leading digit (0 for zero).
fn exponent(v: f64) -> i32 {
    if v == 0.0 || !v.is_finite() {
        0
    } else {
        v.abs().log10().floor() as i32
    }
}

/// Whether `v` reads well in fixed notation: zero, or a magnitude from 0.001 to below 1e5.
fn fixed_reads(v: f64) -> bool {
    v == 0.0 || (1e-3..1e5).contains(&v.abs())
}

/// `v` shown down to the decimal place `place` (10^place is its last digit), in scientific
/// notation when `scientific`.
fn at_place(v: f64, place: i32, scientific: bool) -> String {
    if scientific && v != 0.0 {
        let digits = (exponent(v) - place + 1).max(1) as usize;
        format!("{:.*e}", digits - 1, v)
    } else {
        format!("{:.*}", (-place).max(0) as usize, v)
    }
}

/// `v` with `digits` significant digits (at least 1): fixed notation from 0.001 to below 1e5,
/// scientific outside; "n/a" when not finite.
pub fn sig(v: f64, digits: usize) -> String {
    if !v.is_finite() {
        return "n/a".into();
    }
    let place = exponent(v) - digits.max(1) as i32 + 1;
    at_place(v, place, !fixed_reads(v))
}

/// `v` as written, shortest round-trip (a bound a scene gave, a height), in scientific
/// notation outside 0.001 to 1e5.
pub fn plain(v: f64) -> String {
    if fixed_reads(v) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// `v` as written when that is short (a height of 20 d), else to four significant digits
/// (a height of 8.660254037844386 d reads 8.660).
pub fn short(v: f64) -> String {
    let written = plain(v);
    if written.len() <= 7 {
        written
    } else {
        sig(v, 4)
    }
}

/// The decimal place of a value's last shown digit: two significant digits of the interval's
/// half-width when there is one (between 2 and 6 significant digits of the value), else three
/// significant digits.
fn last_place(value: f64, interval: Option<(f64, f64)>) -> i32 {
    let top = exponent(value);
    match interval.map(|(l, h)| 0.5 * (h - l)) {
        Some(half) if half > 0.0 && half.is_finite() => {
            let place = exponent(half) - 1;
            if value == 0.0 {
                place
            } else {
                place.clamp(top - 5, top - 1)
            }
        }
        _ => top - 2,
    }
}

/// `value` and its interval `(low, high)` as text at one precision: the value's digits are
/// those the interval supports; the bounds end at the same decimal place. Returns the value
/// and, with an interval, "low to high".
pub fn estimate(value: f64, interval: Option<(f64, f64)>) -> (String, Option<String>) {
    if !value.is_finite() {
        return ("n/a".into(), None);
    }
    let place = last_place(value, interval);
    let biggest = interval.map_or(value.abs(), |(l, h)| value.abs().max(l.abs()).max(h.abs()));
    // One notation for the value and its bounds, chosen by the largest of them.
    let scientific = !fixed_reads(biggest) || (value != 0.0 && !fixed_reads(value));
    (
        at_place(value, place, scientific),
        interval.map(|(l, h)| {
            format!(
                "{} to {}",
                at_place(l, place, scientific),
                at_place(h, place, scientific)
            )
        }),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn significant_digits_and_notation() {
        assert_eq!(sig(7e-7, 2), "7.0e-7");
        assert_eq!(sig(0.18045112781954886, 3), "0.180");
        assert_eq!(sig(2005.453409179885, 4), "2005");
        assert_eq!(sig(0.0, 3), "0.00");
        assert_eq!(sig(123456.0, 3), "1.23e5");
        assert_eq!(sig(f64::NAN, 3), "n/a");
        assert_eq!(plain(1.05), "1.05");
        assert_eq!(plain(2.5e-7), "2.5e-7");
        assert_eq!(short(20.0), "20");
        assert_eq!(short(8.660254037844386), "8.660");
    }

    #[test]
    fn the_interval_sets_the_digits() {
        // Half-width 0.0166: two digits of it, so the value to 0.001.
        assert_eq!(
            estimate(0.66778, Some((0.65117, 0.68399))),
            ("0.668".into(), Some("0.651 to 0.684".into()))
        );
        // A wide interval: fewer digits.
        assert_eq!(estimate(1.09707, Some((1.04581, 1.14833))).0, "1.097");
        assert_eq!(estimate(1.09707, Some((0.6, 1.6))).0, "1.10");
        // A tiny value keeps its digits in scientific notation.
        assert_eq!(
            estimate(7.1e-7, Some((6.0e-7, 8.2e-7))),
            ("7.1e-7".into(), Some("6.0e-7 to 8.2e-7".into()))
        );
        // No interval: three significant digits.
        assert_eq!(estimate(0.76577, None), ("0.766".into(), None));
        // A distance whose interval reaches 0.
        assert_eq!(
            estimate(0.0, Some((0.0, 0.031))),
            ("0.000".into(), Some("0.000 to 0.031".into()))
        );
    }
}
