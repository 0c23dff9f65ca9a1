//! Procedural textured city (work in progress).
