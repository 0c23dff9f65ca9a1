//! The one error type of scene import.

use std::path::PathBuf;

/// Why a scene could not be imported. Every variant names the file; structural problems also
/// name the glTF element (e.g. `accessors[3]`) or OBJ statement.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    /// The file (or a file it references) could not be read.
    #[error("{path}: cannot read file: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A file that the scene file references (a `.bin` buffer, an `.mtl` library) could not be
    /// read.
    #[error("{path}: {element}: cannot read {}: {source}", file.display())]
    Reference {
        /// The scene file.
        path: PathBuf,
        /// What references it, e.g. `buffers[0]` or `mtllib`.
        element: String,
        /// The referenced file.
        file: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The extension is neither `.gltf`, `.glb` nor `.obj`.
    #[error("{path}: unknown scene format (expected .gltf, .glb or .obj)")]
    UnknownFormat {
        /// The file.
        path: PathBuf,
    },
    /// The file is not well-formed (bad GLB container, bad JSON, bad OBJ syntax).
    #[error("{path}: {problem}")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// What is wrong, e.g. "truncated GLB: header declares 4096 bytes, file has 100".
        problem: String,
    },
    /// A glTF element is invalid or inconsistent (an index out of range, an accessor past the
    /// end of its buffer, an absurd count, ...).
    #[error("{path}: {element}: {problem}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The glTF element, e.g. `meshes[0].primitives[1].indices`.
        element: String,
        /// What is wrong.
        problem: String,
    },
    /// The file requires an extension this importer cannot decode.
    #[error("{path}: requires glTF extension {extension}, which is not supported{hint}")]
    UnsupportedExtension {
        /// The file.
        path: PathBuf,
        /// The extension name.
        extension: String,
        /// Advice, starting with "; ".
        hint: String,
    },
    /// A texture image could not be decoded.
    #[error("{path}: image {image}: {problem}")]
    Image {
        /// The file that holds or references the image.
        path: PathBuf,
        /// Which image (index and name or URI).
        image: String,
        /// What went wrong.
        problem: String,
    },
    /// The imported geometry is unusable (no triangles, NaN positions, ...).
    #[error("{path}: {source}")]
    Scene {
        /// The file.
        path: PathBuf,
        /// The structural problem.
        source: ref_scene::SceneError,
    },
}

impl ImportError {
    pub(crate) fn invalid(path: &std::path::Path, element: impl Into<String>, problem: impl Into<String>) -> Self {
        ImportError::Invalid { path: path.to_owned(), element: element.into(), problem: problem.into() }
    }

    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        ImportError::Io { path: path.to_owned(), source }
    }
}
