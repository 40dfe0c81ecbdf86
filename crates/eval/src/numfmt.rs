//! Float text as the reference writes it: numpy.savetxt's `%.18e` and Python's `str(float)`.

/// `x` as C's `printf("%.18e")` prints it (numpy.savetxt's default `fmt`): `1.000000000000000056e-01`.
pub fn savetxt_float(x: f64) -> String {
    if !x.is_finite() {
        return non_finite(x).to_string();
    }
    let s = format!("{x:.18e}");
    let (mantissa, exp) = split_exponent(&s);
    format!("{mantissa}e{}", c_exponent(exp))
}

/// `x` as Python's `str(float)` / `repr(float)` prints it: shortest round-trip digits, positional
/// for decimal exponents -4..16 (`0.0001`, `123.0`), scientific otherwise (`1e-05`, `1.5e+16`).
pub fn python_float(x: f64) -> String {
    if !x.is_finite() {
        return non_finite(x).to_string();
    }
    let s = format!("{x:e}");
    let (mantissa, exp) = split_exponent(&s);
    let (sign, mantissa) = match mantissa.strip_prefix('-') {
        Some(rest) => ("-", rest),
        None => ("", mantissa),
    };
    let digits: String = mantissa.chars().filter(|c| *c != '.').collect();
    if (-4..16).contains(&exp) {
        let point = exp + 1; // digits before the decimal point
        let body = if point <= 0 {
            format!("0.{}{digits}", "0".repeat(point.unsigned_abs() as usize))
        } else {
            let point = point as usize;
            if digits.len() > point {
                format!("{}.{}", &digits[..point], &digits[point..])
            } else {
                format!("{digits}{}.0", "0".repeat(point - digits.len()))
            }
        };
        format!("{sign}{body}")
    } else {
        format!("{sign}{mantissa}e{}", c_exponent(exp))
    }
}

/// Splits Rust's `{:e}` output into mantissa and decimal exponent.
fn split_exponent(s: &str) -> (&str, i32) {
    match s.split_once('e') {
        // Rust's `{:e}` always writes a valid integer exponent.
        Some((m, e)) => (m, e.parse().unwrap_or(0)),
        None => (s, 0),
    }
}

/// A C-style exponent: sign and at least two digits (`+05`, `-12`, `+308`).
fn c_exponent(exp: i32) -> String {
    format!(
        "{}{:02}",
        if exp < 0 { '-' } else { '+' },
        exp.unsigned_abs()
    )
}

fn non_finite(x: f64) -> &'static str {
    if x.is_nan() {
        "nan"
    } else if x > 0.0 {
        "inf"
    } else {
        "-inf"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Expected strings printed by CPython 3 / numpy 2 (`'%.18e' % x`, `str(x)`).
    #[test]
    fn savetxt_matches_c_printf() {
        let cases = [
            (0.1, "1.000000000000000056e-01"),
            (-2.5, "-2.500000000000000000e+00"),
            (1e-7, "9.999999999999999547e-08"),
            (123456.789, "1.234567890000000043e+05"),
            (0.0, "0.000000000000000000e+00"),
            (-0.0, "-0.000000000000000000e+00"),
            (1.0 / 3.0, "3.333333333333333148e-01"),
            (std::f64::consts::PI, "3.141592653589793116e+00"),
            (5e-324, "4.940656458412465442e-324"),
            (1e22, "1.000000000000000000e+22"),
            // an exact tie at the 19th digit: C rounds half to even
            (1000000000000001.0 / 128.0, "7.812500000000007812e+12"),
            (f64::NAN, "nan"),
            (f64::NEG_INFINITY, "-inf"),
        ];
        for (x, want) in cases {
            assert_eq!(savetxt_float(x), want, "{x:?}");
        }
    }

    #[test]
    fn python_str_of_float() {
        let cases = [
            (0.1, "0.1"),
            (1e-5, "1e-05"),
            (1e16, "1e+16"),
            (123.0, "123.0"),
            (1.5e-4, "0.00015"),
            (0.0001, "0.0001"),
            (-0.0, "-0.0"),
            (0.0, "0.0"),
            (1e-7, "1e-07"),
            (0.30000000000000004, "0.30000000000000004"),
            (5.764607523034235e18, "5.764607523034235e+18"),
            (9.5367431640625e-07, "9.5367431640625e-07"),
            (-1234.5678, "-1234.5678"),
            (1e15, "1000000000000000.0"),
            (-3.25e-300, "-3.25e-300"),
        ];
        for (x, want) in cases {
            assert_eq!(python_float(x), want, "{x:?}");
            assert_eq!(python_float(x).parse::<f64>().ok(), Some(x));
        }
    }
}
