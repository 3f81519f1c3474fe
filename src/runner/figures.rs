//! A report's figures, each declared once beside its field ([`report_with_figures!`]):
//! the field is the JSON key, and its [`Figure`] entry gives the words, the unit and how
//! a comparison pools it, from which the run's summary, compare's table and its CSV
//! columns are made. A new figure is one field with its figure line.

/// How the values of one figure over a run's clusters, or over a method's runs, make one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Combine {
    /// The largest of the values there are.
    Max,
    /// The smallest of the values there are.
    Min,
    /// The sum.
    Sum,
    /// The mean of the values there are.
    Mean,
    /// The root mean square.
    Rms,
    /// The largest, and none when any value is missing (the last cluster to arrive,
    /// when every one arrived).
    MaxOfAll,
}

impl Combine {
    /// The values combined (none when there is none to combine).
    pub fn of(self, values: impl IntoIterator<Item = Option<f64>>) -> Option<f64> {
        let values: Vec<Option<f64>> = values.into_iter().collect();
        let present = || values.iter().flatten().copied();
        let count = present().count();
        if count == 0 {
            return None;
        }
        Some(match self {
            Combine::Max => present().fold(f64::MIN, f64::max),
            Combine::Min => present().fold(f64::MAX, f64::min),
            Combine::Sum => present().sum(),
            Combine::Mean => present().sum::<f64>() / count as f64,
            Combine::Rms => (present().map(|v| v * v).sum::<f64>() / count as f64).sqrt(),
            Combine::MaxOfAll if count < values.len() => return None,
            Combine::MaxOfAll => present().fold(f64::MIN, f64::max),
        })
    }
}

/// What a figure is, whatever report it is of: its key, words, unit, digits and how a
/// comparison pools it.
#[derive(Debug)]
pub struct FigureInfo {
    /// Its key in the report's JSON (the field's name) and in compare's CSV.
    pub key: &'static str,
    /// Its name in words, for tables.
    pub label: &'static str,
    /// Its unit as tables print it (`m`, `deg`, `s`, `%`; empty for a count or a ratio).
    pub unit: &'static str,
    /// Digits after the point in tables.
    pub digits: usize,
    /// How a comparison pools a cluster figure over a run's clusters (none: a run's own
    /// figure, or one compare leaves out).
    pub over_clusters: Option<Combine>,
    /// How a comparison's table pools it over a method's runs (none: only in its CSV).
    pub over_runs: Option<Combine>,
}

impl FigureInfo {
    /// `value` as a number with at least `min_digits` digits after the point (more if the
    /// figure has them), without its unit; a `%` figure is a fraction printed as a
    /// percentage.
    pub fn number(&self, value: f64, min_digits: usize) -> String {
        let digits = self.digits.max(min_digits);
        match self.unit {
            "%" => format!("{:.digits$}", 100.0 * value),
            _ => format!("{value:.digits$}"),
        }
    }

    /// `value` as tables print it: its digits and unit, `-` for none.
    pub fn format(&self, value: Option<f64>) -> String {
        match (value, self.unit) {
            (None, _) => "-".into(),
            (Some(v), "") => self.number(v, 0),
            (Some(v), unit) => format!("{} {unit}", self.number(v, 0)),
        }
    }

    /// Its label with its unit in brackets, as a table's heading: `min clearance (m)`.
    pub fn heading(&self) -> String {
        match self.unit {
            "" => self.label.to_string(),
            unit => format!("{} ({unit})", self.label),
        }
    }
}

/// One figure of a report of type `R`: what it is, and its value in a report.
#[derive(Debug)]
pub struct Figure<R> {
    /// What it is.
    pub info: FigureInfo,
    /// Its value in a report (none: null in the JSON).
    pub value: fn(&R) -> Option<f64>,
}

/// A figure's field as a number: counts and optional numbers alike.
pub trait FigureValue {
    /// The number (none for a null).
    fn figure_value(&self) -> Option<f64>;
}

impl FigureValue for f64 {
    fn figure_value(&self) -> Option<f64> {
        Some(*self)
    }
}

impl FigureValue for Option<f64> {
    fn figure_value(&self) -> Option<f64> {
        *self
    }
}

impl FigureValue for u64 {
    fn figure_value(&self) -> Option<f64> {
        Some(*self as f64)
    }
}

impl FigureValue for u32 {
    fn figure_value(&self) -> Option<f64> {
        Some(f64::from(*self))
    }
}

/// Declares a report struct whose figures are marked where their fields are: a field
/// preceded by `[label, unit, digits, over_clusters, over_runs]` (the last two a
/// [`Combine`] or `None`, as in [`Figure`]) is a figure, listed in the struct's
/// `FIGURES` in the order of the fields.
macro_rules! report_with_figures {
    (
        $(#[$struct_attr:meta])*
        pub struct $name:ident {
            $(
                $(#[$attr:meta])*
                $([$label:literal, $unit:literal, $digits:literal, $clusters:ident, $runs:ident])?
                pub $field:ident : $ty:ty,
            )*
        }
    ) => {
        $(#[$struct_attr])*
        pub struct $name {
            $(
                $(#[$attr])*
                pub $field: $ty,
            )*
        }

        impl $name {
            /// Its figures, in the order of its fields.
            pub const FIGURES: &'static [$crate::runner::Figure<$name>] = &[
                $($(
                    $crate::runner::Figure {
                        info: $crate::runner::FigureInfo {
                            key: stringify!($field),
                            label: $label,
                            unit: $unit,
                            digits: $digits,
                            over_clusters: report_with_figures!(@combine $clusters),
                            over_runs: report_with_figures!(@combine $runs),
                        },
                        value: |r: &$name| $crate::runner::FigureValue::figure_value(&r.$field),
                    },
                )?)*
            ];

            /// The figure called `key`.
            pub fn figure(key: &str) -> Option<&'static $crate::runner::Figure<$name>> {
                Self::FIGURES.iter().find(|f| f.info.key == key)
            }
        }
    };
    (@combine None) => { None };
    (@combine $combine:ident) => { Some($crate::runner::Combine::$combine) };
}

pub(crate) use report_with_figures;

#[cfg(test)]
mod tests {
    use bevy::prelude::Entity;

    use super::*;
    use crate::math::ClusterKindName;
    use crate::metrics::ClusterMetrics;
    use crate::runner::{ClusterReport, RunReport, summary_rows};

    #[test]
    fn a_figure_prints_its_digits_and_unit_and_a_fraction_as_a_percentage() {
        let figure = |key| &ClusterReport::figure(key).unwrap().info;
        assert_eq!(
            figure("max_shape_error_m").format(Some(0.01234)),
            "0.0123 m"
        );
        assert_eq!(figure("saturated_fraction").format(Some(0.125)), "12.5 %");
        assert_eq!(figure("plans").format(Some(3.0)), "3");
        assert_eq!(figure("time_to_goal_s").format(None), "-");
        assert_eq!(
            RunReport::figure("min_clearance_m").unwrap().info.heading(),
            "min clearance (m)"
        );
        assert!(ClusterReport::figure("name").is_none(), "not a figure");
    }

    #[test]
    fn the_summary_has_a_row_for_each_figure_the_run_has() {
        let mut metrics = ClusterMetrics::new(Entity::PLACEHOLDER, "pair".into());
        metrics.kind = Some(ClusterKindName::Triangle);
        let mut report = RunReport::from_metrics("s", 1, &Default::default(), 0.5);
        report.cluster = ClusterReport::of(&metrics);
        let rows = summary_rows(&report);
        let has = |label: &str| rows.iter().any(|(l, _)| *l == label);
        for f in RunReport::FIGURES
            .iter()
            .filter(|f| (f.value)(&report).is_some())
        {
            assert!(has(f.info.label), "no row for {}", f.info.key);
        }
        assert!(has("wall time") && has("max shape error") && has("plans"));
        assert!(!has("max separation error"), "a triangle has no separation");
        assert!(!has("min clearance"), "no obstacles, no clearance");
        metrics.kind = Some(ClusterKindName::Pair);
        report.cluster = ClusterReport::of(&metrics);
        let rows = summary_rows(&report);
        assert!(
            rows.iter()
                .any(|(l, v)| *l == "max separation error" && v == "0.000 m")
        );
    }

    #[test]
    fn each_combination_keeps_to_the_values_there_are() {
        let values = [Some(1.0), None, Some(3.0)];
        assert_eq!(Combine::Max.of(values), Some(3.0));
        assert_eq!(Combine::Min.of(values), Some(1.0));
        assert_eq!(Combine::Sum.of(values), Some(4.0));
        assert_eq!(Combine::Mean.of(values), Some(2.0));
        assert_eq!(Combine::Rms.of(values), Some(5f64.sqrt()));
        assert_eq!(Combine::MaxOfAll.of(values), None, "one did not arrive");
        assert_eq!(Combine::MaxOfAll.of([Some(1.0), Some(3.0)]), Some(3.0));
        assert_eq!(Combine::Mean.of([None]), None);
    }
}
