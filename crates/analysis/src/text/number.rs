//! The one number format of every generated page and table: `digits` significant digits in the
//! shortest of fixed and scientific notation, trailing zeros dropped (C's and Python's `%g`):
//! fixed when the decimal exponent e of the rounded value is −4 ≤ e < digits, else
//! `m.mmme-05`. [`number`] is that format at [`DIGITS`]; the unit-bound variants below
//! (percent, percentage points, fixed decimals) are fixed notation with the unit's decimals.
//! Undefined values print as [`MISSING`] or `n/a`, never `NaN`.

/// Significant digits of a number on a page unless the page says otherwise.
pub const DIGITS: usize = 4;

/// The text of a value that is not there (a null, no test).
pub const MISSING: &str = "–";

/// Fraction to percent.
const PERCENT: f64 = 100.0;

/// `x` with `digits` significant digits (`%g`): `0.0061`, `9.16e-05`, `15`, `0.35`.
pub fn significant(x: f64, digits: usize) -> String {
    if x.is_nan() {
        return "nan".to_string();
    }
    if x.is_infinite() {
        return if x > 0.0 { "inf" } else { "-inf" }.to_string();
    }
    let digits = digits.max(1);
    if x == 0.0 {
        return if x.is_sign_negative() { "-0" } else { "0" }.to_string();
    }
    // The exponent after rounding to `digits` significant digits.
    let scientific = format!("{x:.prec$e}", prec = digits - 1);
    let (mantissa, exponent) = scientific
        .split_once('e')
        .expect("Rust's {:e} always has an exponent");
    let exponent: i32 = exponent.parse().expect("an integer exponent");
    if (-4..digits as i32).contains(&exponent) {
        let decimals = (digits as i32 - 1 - exponent).max(0) as usize;
        strip_zeros(&format!("{x:.decimals$}")).to_string()
    } else {
        let sign = if exponent < 0 { '-' } else { '+' };
        format!(
            "{}e{sign}{:02}",
            strip_zeros(mantissa),
            exponent.unsigned_abs()
        )
    }
}

/// Drops the trailing zeros of a decimal fraction, and its point when nothing follows it.
fn strip_zeros(text: &str) -> &str {
    if text.contains('.') {
        text.trim_end_matches('0').trim_end_matches('.')
    } else {
        text
    }
}

/// `x` in the one format at [`DIGITS`] significant digits.
pub fn number(x: f64) -> String {
    significant(x, DIGITS)
}

/// `x` with `digits` significant digits and its sign always written (`+0.000248`, `-0.32`).
pub fn signed(x: f64, digits: usize) -> String {
    let text = significant(x, digits);
    if text.starts_with('-') {
        text
    } else {
        format!("+{text}")
    }
}

/// `x` as [`number`], [`MISSING`] for `None`.
pub fn optional(x: Option<f64>) -> String {
    x.map_or_else(|| MISSING.to_string(), number)
}

/// `mean ± sd` as [`number`]s; the mean alone without an sd, [`MISSING`] without a mean.
pub fn mean_sd(mean: Option<f64>, sd: Option<f64>) -> String {
    match (mean, sd) {
        (Some(m), Some(sd)) => format!("{} ± {}", number(m), number(sd)),
        (Some(m), None) => number(m),
        _ => MISSING.to_string(),
    }
}

/// `x` with `decimals` decimals (fixed notation, for a unit with a conventional precision).
pub fn fixed(x: f64, decimals: usize) -> String {
    format!("{x:.decimals$}")
}

/// A fraction in percent with `decimals` decimals: `83.12 %`; `n/a` for `None`.
pub fn percent(x: Option<f64>, decimals: usize) -> String {
    x.map_or_else(
        || "n/a".to_string(),
        |x| format!("{} %", fixed(x * PERCENT, decimals)),
    )
}

/// A difference of fractions in signed percentage points: `+24.86 pp`; `n/a` for `None`.
pub fn points(x: Option<f64>) -> String {
    x.map_or_else(|| "n/a".to_string(), |x| format!("{:+.2} pp", x * PERCENT))
}

/// A grid value as the figures' axes print it: `0`, `1e-3`, `0.05`, `0.2`.
pub fn grid_value(x: f64) -> String {
    if x == 0.0 {
        return "0".to_string();
    }
    if x.abs() < 0.01 {
        // Rust writes the exponent without padding: `1e-3`.
        return format!("{x:.0e}");
    }
    significant(x, 6)
}

/// A set of grid values: `{0, 1e-3}`.
pub fn grid_set(values: &[f64]) -> String {
    let items: Vec<String> = values.iter().map(|&v| grid_value(v)).collect();
    format!("{{{}}}", items.join(", "))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn significant_is_percent_g() {
        // Each pair checked against Python's format(x, ".4g") / ".3g".
        let four = [
            (0.0061, "0.0061"),
            (0.017773, "0.01777"),
            (15.0, "15"),
            (4.5, "4.5"),
            (1.0, "1"),
            (0.125, "0.125"),
            (9.99951, "10"),
            (1.073e-5, "1.073e-05"),
            (0.00010, "0.0001"),
            (12345.0, "1.234e+04"),
            (-0.000246, "-0.000246"),
            (329300.0, "3.293e+05"),
        ];
        for (x, text) in four {
            assert_eq!(significant(x, 4), text, "{x}");
        }
        assert_eq!(significant(3.05e-5, 3), "3.05e-05");
        assert_eq!(significant(0.000763, 3), "0.000763");
        assert_eq!(significant(0.35, 3), "0.35");
        assert_eq!(significant(1.0, 3), "1");
        assert_eq!(significant(0.0, 4), "0");
    }

    #[test]
    fn grid_values_as_the_axes() {
        assert_eq!(grid_value(0.0), "0");
        assert_eq!(grid_value(1e-3), "1e-3");
        assert_eq!(grid_value(1e-4), "1e-4");
        assert_eq!(grid_value(0.05), "0.05");
        assert_eq!(grid_value(0.2), "0.2");
        assert_eq!(grid_value(0.01), "0.01");
        assert_eq!(grid_set(&[0.0, 1e-3]), "{0, 1e-3}");
    }

    #[test]
    fn units() {
        assert_eq!(percent(Some(0.8312), 2), "83.12 %");
        assert_eq!(points(Some(-0.0032)), "-0.32 pp");
        assert_eq!(signed(0.000248, 3), "+0.000248");
        assert_eq!(signed(-0.000287, 3), "-0.000287");
        assert_eq!(mean_sd(Some(0.5), None), "0.5");
        assert_eq!(optional(None), MISSING);
    }
}
