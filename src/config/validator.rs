//! The validation's collector: one problem per field, each naming its value and rule.

use crate::error::InputError;
use crate::model::JOINTS;
use std::fmt;

pub(super) fn fmt_vec(v: &[f64]) -> String {
    format!("{v:?}")
}

/// Collects "field = value: allowed" messages.
#[derive(Default)]
pub(super) struct Validator {
    pub(super) errors: Vec<InputError>,
}

impl Validator {
    pub(super) fn fail(
        &mut self,
        field: &str,
        value: impl fmt::Display,
        allowed: impl fmt::Display,
    ) {
        self.errors
            .push(InputError::new(field, value, format!("must be {allowed}")));
    }

    /// `lo` (name, value) must be less than `hi`.
    pub(super) fn below(&mut self, lo: (&str, f64), hi: (&str, f64)) {
        if lo.1 >= hi.1 {
            self.fail(lo.0, lo.1, format!("less than {} = {}", hi.0, hi.1));
        }
    }

    /// `lo` and `hi` each pass `each` (lo checked first), and then `lo.1 ≤ hi.1`.
    pub(super) fn ordered(
        &mut self,
        lo: (&str, f64),
        hi: (&str, f64),
        each: fn(&mut Self, &str, f64) -> bool,
    ) {
        if each(self, lo.0, lo.1) && each(self, hi.0, hi.1) {
            self.not_above(lo, hi);
        }
    }

    /// `lo.1 ≤ hi.1`, else `lo` fails with "at most {hi}".
    pub(super) fn not_above(&mut self, lo: (&str, f64), hi: (&str, f64)) {
        if lo.1 > hi.1 {
            self.fail(lo.0, lo.1, format!("at most {} = {}", hi.0, hi.1));
        }
    }

    pub(super) fn finite(&mut self, field: &str, x: f64) -> bool {
        let ok = x.is_finite();
        if !ok {
            self.fail(field, x, "a finite number");
        }
        ok
    }

    /// A length in the model's space (cm): finite and within ±[`crate::model::MAX_COORDINATE`].
    pub(super) fn coordinate(&mut self, field: &str, x: f64) -> bool {
        let max = crate::model::MAX_COORDINATE;
        let ok = x.is_finite() && x.abs() <= max;
        if !ok {
            let shown = if x.is_finite() && x.abs() >= 1e16 {
                format!("{x:e}")
            } else {
                format!("{x}")
            };
            self.fail(
                field,
                shown,
                format!(
                    "a finite length within ±{max:e} cm (beyond it the squared distances lose \
                     the precision a clearance needs)"
                ),
            );
        }
        ok
    }

    pub(super) fn non_negative(&mut self, field: &str, x: f64) -> bool {
        let ok = x.is_finite() && x >= 0.0;
        if !ok {
            self.fail(field, x, "a finite number >= 0");
        }
        ok
    }

    pub(super) fn positive(&mut self, field: &str, x: f64) -> bool {
        let ok = x.is_finite() && x > 0.0;
        if !ok {
            self.fail(field, x, "a finite number > 0");
        }
        ok
    }

    /// A share in [0, 1) of something drawn from D1, which must then stay in the buffer
    /// (`keep_dataset`); returns whether it is fine.
    pub(super) fn d1_share(&mut self, field: &str, x: f64, keep_dataset: bool) -> bool {
        if !(0.0..1.0).contains(&x) {
            self.fail(field, x, "a share in [0, 1)");
            false
        } else if x > 0.0 && !keep_dataset {
            self.fail(
                field,
                x,
                "0 unless psac.keep_dataset = true (D1 must stay in the buffer)",
            );
            false
        } else {
            true
        }
    }

    /// At most `max` (the range of the type a later cast narrows it to, `why`); returns whether
    /// it is.
    pub(super) fn at_most(&mut self, field: &str, x: usize, max: u64, why: &str) -> bool {
        let ok = x as u64 <= max;
        if !ok {
            self.fail(field, x, format!("at most {max} ({why})"));
        }
        ok
    }

    pub(super) fn at_least(&mut self, field: &str, x: usize, min: usize) {
        if x < min {
            self.fail(field, x, format!("at least {min}"));
        }
    }

    /// Six finite values; returns whether it is.
    pub(super) fn joint_vec(&mut self, field: &str, q: &[f64]) -> bool {
        if q.len() != JOINTS {
            self.fail(
                field,
                fmt_vec(q),
                format!("{JOINTS} values, one per joint (got {})", q.len()),
            );
            return false;
        }
        let mut ok = true;
        for (i, &x) in q.iter().enumerate() {
            ok &= self.finite(&format!("{field}[{i}]"), x);
        }
        ok
    }
}
