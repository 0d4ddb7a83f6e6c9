//! Why a scan pair was refused, and why single samples were dropped.

use clem_geom::GeomError;
use thiserror::Error;

/// Which of the two scans a message is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScanRole {
    /// The scan of the skin at rest.
    Rest,
    /// The scan of the skin pressed by the indenter.
    Pressed,
}

impl std::fmt::Display for ScanRole {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Rest => "rest",
            Self::Pressed => "pressed",
        })
    }
}

/// Why a profile could not be measured from two scans.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ScanError {
    /// A scan holds no points at all.
    #[error("the {scan} scan is empty: load a mesh or point cloud with points in it")]
    EmptyScan {
        /// The scan concerned.
        scan: ScanRole,
    },
    /// A point cloud has too few points for a local surface fit anywhere.
    #[error(
        "the {scan} point cloud has {points} points; a local surface fit needs at least {min}: scan more densely or give a mesh"
    )]
    TooFewPoints {
        /// The scan concerned.
        scan: ScanRole,
        /// Points it has.
        points: usize,
        /// Points a fit needs.
        min: usize,
    },
    /// All points of a cloud coincide, so it has no spacing to fit a surface on.
    #[error("the {scan} point cloud has no extent (its points coincide): check the scan file")]
    DegenerateCloud {
        /// The scan concerned.
        scan: ScanRole,
    },
    /// A scan's geometry could not be indexed (a non-finite coordinate, for instance).
    #[error("the {scan} scan cannot be used: {source}")]
    InvalidScan {
        /// The scan concerned.
        scan: ScanRole,
        /// What the geometry code refused.
        source: GeomError,
    },
    /// An option is out of its range.
    #[error("scan option {name} must be {expected}, got {value}")]
    BadOption {
        /// The option, as the user writes it (`step`, `radius`, ...).
        name: &'static str,
        /// What it must be.
        expected: &'static str,
        /// The value given.
        value: f64,
    },
    /// The line direction has no component along the skin at the contact.
    #[error(
        "the line direction ({x}, {y}, {z}) is zero or along the skin normal at the contact: give a direction along the skin"
    )]
    BadDirection {
        /// x component given.
        x: f64,
        /// y component given.
        y: f64,
        /// z component given.
        z: f64,
    },
    /// The contact point is not on the rest scan.
    #[error(
        "the contact point is {distance_mm:.2} mm from the rest scan (at most {limit_mm:.2} mm allowed): give the contact on the scanned skin, in the scans' frame and in mm"
    )]
    ContactOffSurface {
        /// Distance from the contact to the nearest point of the rest scan, mm (infinite when
        /// the scan has nothing near enough to tell).
        distance_mm: f64,
        /// The largest distance accepted, mm.
        limit_mm: f64,
    },
    /// The rest point cloud is there but cannot be fitted at the contact.
    #[error(
        "the rest point cloud cannot be fitted at the contact ({reason}): scan more densely there or pass a larger fit radius"
    )]
    ContactNotFitted {
        /// Why the local fit failed.
        reason: DropReason,
    },
    /// No sample line met the pressed scan.
    #[error(
        "none of the {samples} sample lines meets the pressed scan within {max_mm} mm of the rest scan: the scans do not overlap (check that both are in one frame and in mm)"
    )]
    NoOverlap {
        /// Sample lines tried.
        samples: usize,
        /// How far along each line the pressed scan was looked for, mm.
        max_mm: f64,
    },
    /// The pressed scan does not differ from the rest scan at the contact.
    #[error(
        "all-zero displacement: the pressed scan is {contact_mm:.3} mm from the rest scan at the contact (largest anywhere {largest_mm:.3} mm, at least {min_mm} mm needed): check that the pressed scan is the indented one and the contact is where it was pressed"
    )]
    NoDisplacement {
        /// The displacement measured at the contact, mm.
        contact_mm: f64,
        /// The largest displacement measured anywhere within the radius, mm.
        largest_mm: f64,
        /// The smallest contact displacement accepted, mm.
        min_mm: f64,
    },
}

/// Why one sample was left out of a profile.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum DropReason {
    /// The sample point could not be placed on the rest scan (beyond its edge or a hole).
    OffRestScan,
    /// The line along the normal met nothing of the pressed scan within reach.
    NoHit,
    /// Too few cloud points near the line for a local fit.
    TooFewPoints,
    /// The cloud points near the line do not determine a surface there (all on one side of
    /// the line, or on a curve).
    IllConditioned,
    /// Larger than 3 × the displacement at the contact.
    TooLarge,
    /// Far from its neighbours by the median-absolute-deviation rule.
    Outlier,
}

impl DropReason {
    /// Every reason, in the order reports list them.
    pub const ALL: [DropReason; 6] = [
        Self::OffRestScan,
        Self::NoHit,
        Self::TooFewPoints,
        Self::IllConditioned,
        Self::TooLarge,
        Self::Outlier,
    ];
}

impl std::fmt::Display for DropReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::OffRestScan => "off the rest scan",
            Self::NoHit => "no hit on the pressed scan",
            Self::TooFewPoints => "too few scan points for a local fit",
            Self::IllConditioned => "ill-conditioned local fit",
            Self::TooLarge => "larger than 3x the contact displacement",
            Self::Outlier => "outlier",
        })
    }
}
