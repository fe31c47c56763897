//! Units a spec may write its numbers in, and their SI factors.
//!
//! The paper's weights carry no units; a spec states them, and everything is
//! converted to SI (m, m/s, rad, rad/s, V) before design. A unit must measure
//! the same quantity as the variable it is attached to (no `deg` on a
//! velocity).

/// The physical quantity of a variable, for unit checks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// Length.
    Length,
    /// Speed.
    Speed,
    /// Angle.
    Angle,
    /// Angular rate.
    Rate,
    /// Voltage.
    Voltage,
    /// Anything else (user models): only `"1"`/`"si"` apply.
    Other,
}

impl Quantity {
    /// The quantity measured by an SI unit name as used by the models.
    pub fn of_si_unit(unit: &str) -> Self {
        match unit {
            "m" => Self::Length,
            "m/s" => Self::Speed,
            "rad" => Self::Angle,
            "rad/s" => Self::Rate,
            "V" => Self::Voltage,
            _ => Self::Other,
        }
    }
}

/// SI value of one `unit` of a variable measuring `q`; `None` when the unit
/// is unknown or measures another quantity.
pub fn si_factor(unit: &str, q: Quantity) -> Option<f64> {
    let deg = std::f64::consts::PI / 180.0;
    let (factor, of) = match unit {
        "si" | "1" => return Some(1.0),
        "m" => (1.0, Quantity::Length),
        "cm" => (1e-2, Quantity::Length),
        "mm" => (1e-3, Quantity::Length),
        "m/s" => (1.0, Quantity::Speed),
        "cm/s" => (1e-2, Quantity::Speed),
        "mm/s" => (1e-3, Quantity::Speed),
        "rad" => (1.0, Quantity::Angle),
        "deg" => (deg, Quantity::Angle),
        "rad/s" => (1.0, Quantity::Rate),
        "deg/s" => (deg, Quantity::Rate),
        "V" => (1.0, Quantity::Voltage),
        "kV" => (1e3, Quantity::Voltage),
        _ => return None,
    };
    (of == q).then_some(factor)
}

/// Units accepted for a quantity, for error messages.
pub fn accepted(q: Quantity) -> &'static str {
    match q {
        Quantity::Length => "m, cm, mm, si",
        Quantity::Speed => "m/s, cm/s, mm/s, si",
        Quantity::Angle => "rad, deg, si",
        Quantity::Rate => "rad/s, deg/s, si",
        Quantity::Voltage => "V, kV, si",
        Quantity::Other => "si",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn factors_and_mismatches() {
        assert_eq!(si_factor("mm", Quantity::Length), Some(1e-3));
        assert_eq!(
            si_factor("deg", Quantity::Angle),
            Some(std::f64::consts::PI / 180.0)
        );
        assert_eq!(si_factor("deg", Quantity::Speed), None);
        assert_eq!(si_factor("furlong", Quantity::Length), None);
        assert_eq!(si_factor("si", Quantity::Other), Some(1.0));
    }
}
