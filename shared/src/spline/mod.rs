//! B-splines for joint trajectories (chapter 4, eq 4.8 and section 4.3.3).
//!
//! - [`BSpline`]: a clamped B-spline of any degree ≤ 7 over s ∈ [0, 1], vector-valued (one
//!   coordinate per joint); evaluation of position to jerk without allocation.
//! - [`MultiSegment`]: N_seg segments with measured C0/C1/C2 continuity, exact conversion to
//!   one B-spline for the wire.
//! - [`PiecewisePoly`]: the same curve in power form per span, for fast repeated sampling.
//! - [`ControlTable`] + [`SpanCursor`]: the curve as it arrives on the wire, converted to power
//!   form one span at a time as sampling reaches it; hull-first limit checks.
//! - [`fit`], [`fit_segments`]: least-squares fits through samples (eq 4.24).
//! - [`TimeScaling`]: s(t) over a duration T, the chain rule to joint velocities, and
//!   [`min_duration`] under velocity and acceleration limits ([`speed_bounds`],
//!   [`accel_bounds`]: the bounds planner and executor both use).

mod accel;
mod basis;
mod bspline;
mod fit;
mod multi;
mod poly;
mod table;
mod timing;

pub use accel::accel_bounds_with;
pub use basis::{BasisDerivs, MAX_DEGREE, MAX_ORDER, basis_derivs, basis_derivs_n, find_span};
pub use bspline::BSpline;
pub use fit::{FitOptions, FitReport, fit, fit_segments, fit_with_knots};
pub use multi::MultiSegment;
pub use poly::PiecewisePoly;
pub use table::{ControlTable, RowScreen, ScreenLimits, SpanCursor};
pub use timing::{
    MinDuration, ProfileKind, Quantity, TimeProfile, TimeScaling, accel_bounds, apply_chain_rule, min_duration,
    min_duration_detail, speed_bounds, speed_bounds_with,
};

/// What is wrong with a spline, a fit or a time scaling.
#[derive(Debug, Clone, PartialEq)]
pub enum SplineError {
    /// Degree outside 1..=max.
    BadDegree {
        /// Given.
        degree: usize,
        /// Supported maximum.
        max: usize,
    },
    /// Dimension zero.
    BadDimension {
        /// Given.
        dim: usize,
    },
    /// Control array length not a multiple of the dimension.
    ControlLength {
        /// Length given.
        len: usize,
        /// Dimension.
        dim: usize,
    },
    /// Fewer than degree + 1 control points.
    TooFewControlPoints {
        /// Given.
        n_ctrl: usize,
        /// Degree.
        degree: usize,
    },
    /// Knot count is not n_ctrl + degree + 1.
    KnotCount {
        /// Given.
        knots: usize,
        /// Needed.
        expected: usize,
    },
    /// A knot is NaN or infinite.
    NonFiniteKnot {
        /// Its index.
        index: usize,
    },
    /// Knots decrease.
    KnotsDecreasing {
        /// Index of the offending knot.
        index: usize,
        /// Previous knot.
        prev: f64,
        /// Offending value.
        value: f64,
    },
    /// The first / last degree + 1 knots are not 0 / 1.
    NotClamped {
        /// Degree.
        degree: usize,
    },
    /// An interior knot repeats more than degree + 1 times.
    KnotMultiplicity {
        /// The knot.
        knot: f64,
        /// Its multiplicity.
        multiplicity: usize,
        /// Allowed.
        max: usize,
    },
    /// A knot to insert lies outside (0, 1).
    KnotOutOfDomain {
        /// The knot.
        knot: f64,
    },
    /// A control point holds NaN or infinity.
    NonFiniteControl {
        /// Point index.
        point: usize,
        /// Coordinate.
        coord: usize,
    },
    /// Samples are inconsistent.
    Samples {
        /// What is wrong.
        reason: String,
    },
    /// The least-squares system is singular: some basis function has no samples.
    Underdetermined {
        /// Control points asked for.
        n_ctrl: usize,
        /// Samples given.
        samples: usize,
    },
    /// Segments are inconsistent.
    Segments {
        /// What is wrong.
        reason: String,
    },
    /// A time scaling is unusable.
    Timing {
        /// What is wrong.
        reason: String,
    },
}

impl core::fmt::Display for SplineError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::BadDegree { degree, max } => write!(f, "spline degree {degree} is outside 1..={max}"),
            Self::BadDimension { dim } => write!(f, "spline dimension {dim} must be at least 1"),
            Self::ControlLength { len, dim } => {
                write!(f, "{len} control values are not a whole number of {dim}-dimensional points")
            }
            Self::TooFewControlPoints { n_ctrl, degree } => {
                write!(f, "{n_ctrl} control points are too few for degree {degree} (need {})", degree + 1)
            }
            Self::KnotCount { knots, expected } => {
                write!(f, "{knots} knots given, {expected} needed (control points + degree + 1)")
            }
            Self::NonFiniteKnot { index } => write!(f, "knot {index} is not finite"),
            Self::KnotsDecreasing { index, prev, value } => {
                write!(f, "knot {index} = {value} is below the previous knot {prev}; knots must not decrease")
            }
            Self::NotClamped { degree } => {
                write!(f, "knot vector must start with {0} zeros and end with {0} ones (clamped over [0, 1])", degree + 1)
            }
            Self::KnotMultiplicity { knot, multiplicity, max } => {
                write!(f, "knot {knot} repeats {multiplicity} times, at most {max} allowed")
            }
            Self::KnotOutOfDomain { knot } => write!(f, "knot {knot} must lie strictly inside (0, 1)"),
            Self::NonFiniteControl { point, coord } => write!(f, "control point {point}, coordinate {coord} is not finite"),
            Self::Samples { reason } => write!(f, "samples: {reason}"),
            Self::Underdetermined { n_ctrl, samples } => write!(
                f,
                "fit with {n_ctrl} control points is underdetermined by {samples} samples (a basis function has no samples under it); use fewer control points, more samples, or smoothing"
            ),
            Self::Segments { reason } => write!(f, "segments: {reason}"),
            Self::Timing { reason } => write!(f, "time scaling: {reason}"),
        }
    }
}

impl core::error::Error for SplineError {}
