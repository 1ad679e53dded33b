//! The `unit` attribute of TORCS parameter files, converted to SI as TORCS's `GfParmGetNum`
//! does (lengths to metres, angles to radians, percentages to fractions).

/// Factor that turns a value written in `unit` into SI, or `None` for an unknown unit.
pub fn to_si_factor(unit: &str) -> Option<f64> {
    let f = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "m" => 1.0,
        "cm" => 0.01,
        "mm" => 0.001,
        "km" => 1000.0,
        "ft" | "feet" => 0.3048,
        "in" | "inch" | "inches" => 0.0254,
        "deg" => std::f64::consts::PI / 180.0,
        "rad" => 1.0,
        "%" => 0.01,
        "s" => 1.0,
        "kg" => 1.0,
        "lbs" => 0.453_592_37,
        "n" => 1.0,
        "km/h" => 1.0 / 3.6,
        "mph" => 0.447_04,
        "rpm" => std::f64::consts::PI / 30.0,
        "n.m" => 1.0,
        _ => return None,
    };
    Some(f)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_torcs_length_and_angle_unit_converts() {
        assert_eq!(to_si_factor("m"), Some(1.0));
        assert_eq!(to_si_factor(""), Some(1.0));
        assert!((to_si_factor("ft").unwrap() - 0.3048).abs() < 1e-12);
        assert!((to_si_factor("cm").unwrap() - 0.01).abs() < 1e-12);
        assert!((to_si_factor("mm").unwrap() - 0.001).abs() < 1e-12);
        assert!((to_si_factor("deg").unwrap() * 180.0 - std::f64::consts::PI).abs() < 1e-12);
        assert_eq!(to_si_factor("rad"), Some(1.0));
        assert_eq!(to_si_factor("%"), Some(0.01));
        assert_eq!(to_si_factor("furlong"), None);
    }
}
