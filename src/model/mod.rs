//! The float64 CPU reference of the P-SAC model (SPEC.md §1–5).
//!
//! Every GPU kernel is tested against these functions, so they favour clarity and exactness
//! over speed. The numerical cores are generic over the float type (`f64` is the reference;
//! `f32` is the rayon twin the benches compare the kernels with). Units: centimetres, radians,
//! seconds.

pub mod fitness;
pub mod geometry;
pub mod reward;
pub mod robot;
pub mod shield;
pub mod trajectory;

pub use fitness::{evaluate_fitness, FitnessParams, FitnessResult};
pub use geometry::{
    joint_axis, link_clearance, link_wire_vectors, margin_gradient, point_segment_distance,
    segment_closest, segment_distance, segment_vector, shield, tightest_margin, Clearance, Wire,
};
pub use reward::{step_reward, Outcome, RewardKind, RewardParams, RewardTerms, Rule, StepOutcome};
pub use robot::{DhRow, Robot, JOINTS};
pub use shield::{pair_margins, shield_all};

/// The largest coordinate (cm) a wire end may have (and the largest wire radius): beyond it
/// the squared lengths of the segment distance lose the precision a clearance needs (at 1e160
/// they overflow), so configs, scenario files and the planner refuse it.
pub const MAX_COORDINATE: f64 = 1e6;
pub use trajectory::{Boundary, Sextic, DIMS};

/// The paper's observation length (SPEC §5): q, q_l, q_g, d, d_l.
pub const OBS: usize = 5 * JOINTS;

/// What the extended observation adds after the paper's: per link, the vector towards its
/// nearest wire, as long as the link's margin to it ([`link_wire_vectors`]), x, y, z link after
/// link.
pub const WIRE_VECTORS: usize = 3 * JOINTS;

/// What the gradient observation adds after the extended one's: per joint, the derivative
/// of the smallest link margin ([`margin_gradient`]).
pub const MARGIN_GRADIENT: usize = JOINTS;

/// What the environment observes (`env.observation`).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum Observation {
    /// The paper's 30 values: `q`, `q_l`, `q_g`, `d`, `d_l`.
    #[default]
    Paper,
    /// The paper's 30, then per link the vector towards its nearest wire, as long as the link's
    /// margin to it (distance − r_L − r_O − r_safe; capped like the distance): 48 values.
    /// Beyond the paper: the distance alone says neither where a wire is nor, when wire radii
    /// differ, how far the link is from touching it.
    Extended,
    /// The extended observation's 48, then per joint the derivative (cm/rad) of the smallest
    /// link margin ([`margin_gradient`]): 54 values. Beyond the paper: the wire vectors say
    /// where the nearest wire is in space; this says which joint motion closes on it, which
    /// otherwise the networks must learn through the robot's Jacobian from the few
    /// transitions near a wire.
    Gradient,
}

impl Observation {
    /// Every observation, narrowest first.
    pub const ALL: [Observation; 3] = [
        Observation::Paper,
        Observation::Extended,
        Observation::Gradient,
    ];

    /// Values per observation.
    pub const fn width(self) -> usize {
        match self {
            Observation::Paper => OBS,
            Observation::Extended => OBS + WIRE_VECTORS,
            Observation::Gradient => OBS + WIRE_VECTORS + MARGIN_GRADIENT,
        }
    }

    /// The observation of this width, if any (a saved policy's input width).
    pub fn of_width(width: usize) -> Option<Observation> {
        Observation::ALL.into_iter().find(|o| o.width() == width)
    }

    /// Its name in configs.
    pub fn name(self) -> &'static str {
        match self {
            Observation::Paper => "paper",
            Observation::Extended => "extended",
            Observation::Gradient => "gradient",
        }
    }

    /// Whether it observes the wire vectors (extended and gradient).
    pub const fn has_wire_vectors(self) -> bool {
        !matches!(self, Observation::Paper)
    }
}

/// The float type a model core runs in: `f64` for the reference, `f32` for the CPU twin of the
/// kernels.
pub trait Real: nalgebra::RealField + Copy {
    /// Converts a float64 constant or input into this precision.
    fn lit(x: f64) -> Self;
    /// This value as float64.
    fn to_f64(self) -> f64;
}

impl Real for f64 {
    fn lit(x: f64) -> Self {
        x
    }
    fn to_f64(self) -> f64 {
        self
    }
}

impl Real for f32 {
    fn lit(x: f64) -> Self {
        x as f32
    }
    fn to_f64(self) -> f64 {
        self as f64
    }
}

/// A 3-vector in the model's precision.
pub type V3<T> = nalgebra::Vector3<T>;

/// Builds a vector from a float64 array.
pub fn v3<T: Real>(p: [f64; 3]) -> V3<T> {
    V3::new(T::lit(p[0]), T::lit(p[1]), T::lit(p[2]))
}
