//! GLB export (work in progress).
