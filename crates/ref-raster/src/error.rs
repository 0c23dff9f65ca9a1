//! The crate's error type.

/// Everything that can go wrong when preparing a scene or rendering a view.
#[derive(Debug, thiserror::Error)]
pub enum RasterError {
    /// A [`crate::RasterConfig`] field is out of range.
    #[error("render config: {field}: {problem}")]
    Config {
        /// The field.
        field: &'static str,
        /// What is wrong with it.
        problem: String,
    },
    /// A [`crate::SunLight`] field is out of range.
    #[error("sun light: {field}: {problem}")]
    Light {
        /// The field.
        field: &'static str,
        /// What is wrong with it.
        problem: String,
    },
    /// A [`crate::Camera`] is unusable.
    #[error("camera: {problem}")]
    Camera {
        /// What is wrong with it.
        problem: String,
    },
    /// The scene refers to something that does not exist or holds unusable data.
    #[error("scene: {element}: {problem}")]
    Scene {
        /// The element (mesh, material, texture) by name and index.
        element: String,
        /// What is wrong with it.
        problem: String,
    },
}
