//! Human labels of the figures: quantity names with units, numbers to three
//! significant digits, and the one table from study parameter keys to them.

use std::borrow::Cow;

use crate::study::InputValue;

/// A plotted quantity: its name, the unit it is drawn in and the factor
/// from its stored (SI) value to that unit.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Quantity {
    pub name: Cow<'static, str>,
    pub unit: &'static str,
    pub scale: f64,
}

impl Quantity {
    const fn new(name: &'static str, unit: &'static str, scale: f64) -> Self {
        Self {
            name: Cow::Borrowed(name),
            unit,
            scale,
        }
    }

    /// Axis label: "frequency [kHz]", or the bare name without a unit.
    pub fn axis(&self) -> String {
        if self.unit.is_empty() {
            self.name.to_string()
        } else {
            format!("{} [{}]", self.name, self.unit)
        }
    }

    /// A stored value in the drawn unit, to 3 significant digits: "41 kHz".
    pub fn value(&self, v: f64) -> String {
        let n = sig3(v * self.scale);
        if self.unit.is_empty() {
            n
        } else {
            format!("{n} {}", self.unit)
        }
    }
}

/// Name, drawn unit and scale of a study parameter key (`crate::study::PARAMETERS`)
/// or of a result drawn on an x axis; unknown keys read as their words.
pub(crate) fn parameter(key: &str) -> Quantity {
    match key {
        "frequency_hz" => Quantity::new("frequency", "kHz", 1e-3),
        "voltage_v" => Quantity::new("voltage", "V", 1.0),
        "voltage_a_v" => Quantity::new("voltage A", "V", 1.0),
        "voltage_b_v" => Quantity::new("voltage B", "V", 1.0),
        "phase_deg" => Quantity::new("phase B - A", "deg", 1.0),
        "preload_n" => Quantity::new("preload", "N", 1.0),
        "speed_rpm" => Quantity::new("speed", "rpm", 1.0),
        "torque_nm" => Quantity::new("load torque", "N m", 1.0),
        "friction_coefficient" => Quantity::new("friction coefficient", "", 1.0),
        "friction_law" => Quantity::new("friction law", "", 1.0),
        "interface_roughness_m" => Quantity::new("interface roughness", "nm", 1e9),
        "layer_relaxation_time_s" => Quantity::new("layer relaxation time", "ns", 1e9),
        "layer_shear_stiffness_n_m3" => Quantity::new("layer shear stiffness", "N/m³", 1.0),
        "duration_s" => Quantity::new("duration", "ms", 1e3),
        "contact_fraction" => Quantity::new("contact fraction", "", 1.0),
        _ => Quantity {
            name: Cow::Owned(key.replace('_', " ")),
            unit: "",
            scale: 1.0,
        },
    }
}

/// One input as a legend reads it: "preload 150 N", "friction law coulomb".
pub(crate) fn input(key: &str, v: &InputValue) -> String {
    let q = parameter(key);
    match v {
        InputValue::Number(x) => format!("{} {}", q.name, q.value(*x)),
        InputValue::Text(t) => format!("{} {t}", q.name),
    }
}

/// Several inputs, comma-separated: "preload 150 N, voltage 170 V".
pub(crate) fn inputs<'a>(inputs: impl IntoIterator<Item = &'a (String, InputValue)>) -> String {
    inputs
        .into_iter()
        .map(|(k, v)| input(k, v))
        .collect::<Vec<_>>()
        .join(", ")
}

/// `v` rounded to 3 significant digits, trailing zeros dropped: plain from
/// 1e-3 to below 1e5 ("13.3", "0.00133", "39200"), else "1.33e-8".
pub(crate) fn sig3(v: f64) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    if v == 0.0 {
        return "0".into();
    }
    let mut e = v.abs().log10().floor() as i32;
    let step = 10f64.powi(e - 2);
    let r = (v / step).round() * step;
    // Rounding up can carry into the next decade (999.6 -> 1000).
    if r.abs() >= 10f64.powi(e + 1) {
        e += 1;
    }
    if (-3..5).contains(&e) {
        let decimals = (2 - e).max(0) as usize;
        trim_zeros(format!("{r:.decimals$}"))
    } else {
        let s = format!("{r:.2e}");
        let (m, exp) = s.split_once('e').unwrap_or((&s, "0"));
        format!("{}e{exp}", trim_zeros(m.to_string()))
    }
}

fn trim_zeros(s: String) -> String {
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn three_significant_digits() {
        let cases = [
            (1.3333e-8, "1.33e-8"),
            (13.333, "13.3"),
            (0.0013333, "0.00133"),
            (39161.45, "39200"),
            (150.0, "150"),
            (0.1, "0.1"),
            (999.6, "1000"),
            (99960.0, "1e5"),
            (2.5e11, "2.5e11"),
            (-0.12345, "-0.123"),
            (0.0, "0"),
            (1.0, "1"),
            (0.000_999_9, "0.001"),
            (0.000_123_4, "1.23e-4"),
        ];
        for (v, s) in cases {
            assert_eq!(sig3(v), s, "{v}");
        }
    }

    #[test]
    fn axis_labels_name_the_quantity_and_its_unit() {
        assert_eq!(parameter("frequency_hz").axis(), "frequency [kHz]");
        assert_eq!(parameter("speed_rpm").axis(), "speed [rpm]");
        assert_eq!(parameter("torque_nm").axis(), "load torque [N m]");
        assert_eq!(parameter("preload_n").axis(), "preload [N]");
        assert_eq!(parameter("contact_fraction").axis(), "contact fraction");
        assert_eq!(parameter("some_new_key").axis(), "some new key");
    }

    #[test]
    fn legend_values_in_the_drawn_unit() {
        let n = |x: f64| InputValue::Number(x);
        assert_eq!(
            input("layer_relaxation_time_s", &n(1.3333e-8)),
            "layer relaxation time 13.3 ns"
        );
        assert_eq!(input("frequency_hz", &n(40_800.0)), "frequency 40.8 kHz");
        assert_eq!(
            input("interface_roughness_m", &n(3.016e-7)),
            "interface roughness 302 nm"
        );
        assert_eq!(
            input("layer_shear_stiffness_n_m3", &n(2.5e11)),
            "layer shear stiffness 2.5e11 N/m³"
        );
        assert_eq!(
            input("friction_coefficient", &n(0.3)),
            "friction coefficient 0.3"
        );
        assert_eq!(
            input("friction_law", &InputValue::Text("coulomb".into())),
            "friction law coulomb"
        );
        let both = [
            ("preload_n".to_string(), n(150.0)),
            ("voltage_v".to_string(), n(170.0)),
        ];
        assert_eq!(inputs(&both), "preload 150 N, voltage 170 V");
    }
}
