//! The checks of `psac model`: an input beyond float32's range (for the kernels), a sextic
//! duration out of range, and a result that overflowed or is undefined, each with a message
//! that names the field.

use super::input::{FitnessOut, WireIn};
use psac::model;
use serde_json::Value;

/// `x` as written in messages: plain, or in exponent form when that is long.
fn num(x: f64) -> String {
    if x != 0.0 && x.is_finite() && !(1e-6..1e16).contains(&x.abs()) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// A line's text, or why it has none.
pub(super) fn text(line: &Result<String, String>) -> Result<&str, String> {
    line.as_deref().map_err(Clone::clone)
}

/// Fails when the result `field` is not a finite number: the computation overflowed
/// (`precision`: float64 on the CPU, float32 in the kernels).
pub(super) fn finite(field: &str, x: f64, precision: &str) -> Result<(), String> {
    if x.is_finite() {
        Ok(())
    } else {
        Err(format!(
            "numeric overflow: {field} = {x} is not a finite number in {precision} (the line's \
             values are too large)"
        ))
    }
}

/// [`finite`] for every element `field[i]`.
pub(super) fn finite_all(field: &str, xs: &[f64], precision: &str) -> Result<(), String> {
    for (i, &x) in xs.iter().enumerate() {
        finite(&format!("{field}[{i}]"), x, precision)?;
    }
    Ok(())
}

/// A distance result: +∞ means "no wire" when there is none; anything else must be finite.
pub(super) fn distance(field: &str, x: f64, no_wires: bool, precision: &str) -> Result<(), String> {
    if no_wires && x == f64::INFINITY {
        Ok(())
    } else {
        finite(field, x, precision)
    }
}

pub(super) const F32: &str = "float32 (the kernels' precision; use --device cpu for float64)";
pub(super) const F64: &str = "float64";

/// Fails when input `field` has a value beyond float32's range (it would become ±∞ on the way
/// to a kernel).
pub(super) fn fits_f32(field: &str, xs: &[f64]) -> Result<(), String> {
    for (i, &x) in xs.iter().enumerate() {
        if (x as f32).is_infinite() {
            return Err(format!(
                "{field}[{i}] = {}: beyond float32's range (±{:e}), which the kernels compute \
                 in; use --device cpu",
                num(x),
                f32::MAX
            ));
        }
    }
    Ok(())
}

/// Fails when input `field` has a coordinate beyond ±[`model::MAX_COORDINATE`] cm: the
/// squared lengths of a distance lose their precision there (and overflow at 1e155).
pub(super) fn coordinates(field: &str, xs: &[f64]) -> Result<(), String> {
    for (i, &x) in xs.iter().enumerate() {
        if !(x.is_finite() && x.abs() <= model::MAX_COORDINATE) {
            return Err(format!(
                "{field}[{i}] = {}: must be a finite coordinate within ±{:e} cm (beyond it the \
                 squared distances lose the precision a clearance needs)",
                num(x),
                model::MAX_COORDINATE
            ));
        }
    }
    Ok(())
}

/// A line's wires as flat values, for [`fits_f32`].
pub(super) fn wire_values(wires: &Option<Vec<WireIn>>) -> Vec<f64> {
    wires
        .iter()
        .flatten()
        .flat_map(|w| w.iter().flatten().copied())
        .collect()
}

/// The duration `field = t` of a sextic: > 0, and neither so large that T⁶ overflows nor so
/// small that T⁵ underflows to 0 (the coefficients divide by T³, T⁴, T⁵), in float64 or, for a
/// kernel, float32.
pub(super) fn duration(field: &str, t: f64, kernel: bool) -> Result<(), String> {
    if t <= 0.0 || !t.is_finite() {
        return Err(format!("{field} = {}: must be > 0", num(t)));
    }
    let (p6, p5, max, min, precision) = if kernel {
        let t = t as f32;
        let (max, min) = (
            f32::MAX.powf(1.0 / 6.0),
            (f32::MIN_POSITIVE * f32::EPSILON).powf(0.2),
        );
        (
            t.powi(6) as f64,
            t.powi(5) as f64,
            max as f64,
            min as f64,
            "float32",
        )
    } else {
        let (max, min) = (
            f64::MAX.powf(1.0 / 6.0),
            (f64::MIN_POSITIVE * f64::EPSILON).powf(0.2),
        );
        (t.powi(6), t.powi(5), max, min, "float64")
    };
    if !p6.is_finite() {
        return Err(format!(
            "{field} = {}: too large: the sextic needs T⁶, which overflows {precision} (T at \
             most about {max:.1e})",
            num(t)
        ));
    }
    if p5 == 0.0 {
        return Err(format!(
            "{field} = {}: too small: T⁵ underflows to 0 in {precision} and the sextic divides \
             by it (T at least about {min:.1e})",
            num(t)
        ));
    }
    Ok(())
}

/// The `fitness` output line of result `out` of parameters `p`, or why there is none: a part
/// that overflowed (named), or a zero cost (f = −1/0), with its real cause.
pub(super) fn fitness_value(
    out: FitnessOut,
    p: &model::FitnessParams,
    precision: &str,
) -> Result<Value, String> {
    finite_all("dtheta", &out.dtheta, precision)?;
    finite("sum_dtheta", out.sum_dtheta, precision)?;
    finite("dL", out.d_l, precision)?;
    distance(
        "min_clearance",
        out.min_clearance,
        p.wires.is_empty(),
        precision,
    )?;
    if !out.f.is_finite() {
        // Its parts are finite: the cost η1·ΣΔθ + η2·ΔL is zero.
        let cost = p.eta_joint * out.sum_dtheta + p.eta_path * out.d_l;
        return Err(if p.start == p.goal {
            format!("the trajectory does not move (eta1·ΣΔθ + eta2·ΔL = {cost}): q_s equals q_g")
        } else {
            format!(
                "the trajectory's cost eta1·ΣΔθ + eta2·ΔL = {} · {} + {} · {} = {cost} is zero, \
                 so f = −1/cost is undefined",
                p.eta_joint, out.sum_dtheta, p.eta_path, out.d_l
            )
        });
    }
    Ok(serde_json::to_value(out).expect("plain data"))
}
