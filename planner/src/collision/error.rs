//! What can be wrong when a collision world is built: a setting, a URDF, or a collision
//! element the world cannot represent. Every variant names where (the field of the cell or
//! scenario, the link or obstacle, the file) and the value, so nothing is skipped silently.

/// Why a mesh cannot become collision geometry.
#[derive(Debug, Clone, PartialEq)]
pub enum MeshError {
    /// `package://name/...` and no folder `name` above the URDF (nor inside one of its
    /// ancestors).
    PackageNotFound {
        /// The package name.
        package: String,
        /// The folder the search started from.
        from: String,
    },
    /// A URI scheme other than `package://` and `file://`.
    UnsupportedUri {
        /// The scheme, e.g. `http`.
        scheme: String,
    },
    /// The file cannot be read.
    Unreadable {
        /// The reader's message.
        reason: String,
    },
    /// Not `.stl`, `.obj` or `.dae`.
    UnknownFormat {
        /// The extension as written ("" when none).
        extension: String,
    },
    /// The loader rejected the file's content.
    Rejected {
        /// The loader's message.
        reason: String,
    },
    /// No triangles.
    Empty,
    /// A scale component that is zero or not finite.
    DegenerateScale {
        /// The scale as written.
        scale: [f64; 3],
    },
    /// A vertex coordinate that is not finite.
    NonFinite {
        /// Index of the vertex.
        vertex: usize,
    },
    /// A triangle naming a vertex that does not exist.
    BadIndex {
        /// Index of the triangle.
        triangle: usize,
        /// The index.
        index: u32,
        /// Number of vertices.
        vertices: usize,
    },
    /// An object whose points lie in a plane (or on a line): it bounds no solid.
    Flat {
        /// The object (its name in the file, or its index).
        object: String,
    },
}

impl core::fmt::Display for MeshError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::PackageNotFound { package, from } => write!(
                f,
                "package '{package}' not found: no folder named '{package}' at or above '{from}', nor inside one of those folders"
            ),
            Self::UnsupportedUri { scheme } => {
                write!(f, "URI scheme '{scheme}://' is not supported (package://, file:// or a path)")
            }
            Self::Unreadable { reason } => write!(f, "{reason}"),
            Self::UnknownFormat { extension } => {
                write!(f, "unknown mesh format '.{extension}' (supported: .stl, .obj, .dae)")
            }
            Self::Rejected { reason } => write!(f, "the mesh loader rejected it: {reason}"),
            Self::Empty => write!(f, "the mesh has no triangles"),
            Self::DegenerateScale { scale } => {
                write!(f, "scale {scale:?}: every component must be finite and non-zero")
            }
            Self::NonFinite { vertex } => write!(f, "vertex {vertex} has a coordinate that is not finite"),
            Self::BadIndex { triangle, index, vertices } => {
                write!(f, "triangle {triangle} names vertex {index}, the mesh has {vertices}")
            }
            Self::Flat { object } => {
                write!(f, "object '{object}' is flat (all its points in a plane): it bounds no solid")
            }
        }
    }
}

/// What is wrong with the input of a collision world.
#[derive(Debug, Clone, PartialEq)]
pub enum CollisionError {
    /// A setting or obstacle value out of range.
    Invalid {
        /// The field, e.g. `collision.margin_m` or `obstacles[1].shape.radius_m`.
        field: String,
        /// The rule broken, with the value.
        reason: String,
    },
    /// A member's URDF cannot be read or parsed.
    Urdf {
        /// The cell field, e.g. `members[0].urdf`.
        field: String,
        /// The file.
        file: String,
        /// Why.
        reason: String,
    },
    /// A collision element the world cannot represent.
    Element {
        /// The field that brought it in: `members[0].urdf`, `obstacles[2].shape`.
        field: String,
        /// Whose element: `link 'arm/link_3' <collision> 0` or `obstacle 'rock'`.
        owner: String,
        /// The file as written, and where it resolved to.
        file: String,
        /// Why.
        reason: String,
    },
}

impl CollisionError {
    /// The field it concerns (for a caller's own error type).
    pub fn field(&self) -> &str {
        match self {
            Self::Invalid { field, .. } | Self::Urdf { field, .. } | Self::Element { field, .. } => field,
        }
    }

    /// Everything but the field.
    pub fn reason(&self) -> String {
        match self {
            Self::Invalid { reason, .. } => reason.clone(),
            Self::Urdf { file, reason, .. } => format!("{file}: {reason}"),
            Self::Element { owner, file, reason, .. } => format!("{owner}: {file}: {reason}"),
        }
    }
}

impl core::fmt::Display for CollisionError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}: {}", self.field(), self.reason())
    }
}

impl core::error::Error for CollisionError {}

pub(super) fn invalid(field: impl Into<String>, reason: impl Into<String>) -> CollisionError {
    CollisionError::Invalid { field: field.into(), reason: reason.into() }
}
