//! The one error type of 3D Tiles reading. Every variant names the file it is about; problems
//! found inside a tileset also name the tile (`root.children[2]`, or `implicit 3/1/4` for an
//! implicit tile).

use std::path::PathBuf;

/// Why a tileset could not be read.
#[derive(Debug, thiserror::Error)]
pub enum TilesError {
    /// A file could not be read (permissions, I/O error).
    #[error("{}: cannot read file: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A file that a tileset, subtree or tile references does not exist.
    #[error("{}: {uri}: missing file {}", referrer.display(), file.display())]
    MissingFile {
        /// The file holding the reference (a tileset JSON, a subtree, an i3dm).
        referrer: PathBuf,
        /// The URI as written.
        uri: String,
        /// Where it was looked for.
        file: PathBuf,
    },
    /// A referenced path exists but is not a regular file (a folder, a device, ...).
    #[error("{}: not a regular file", path.display())]
    NotAFile {
        /// The path.
        path: PathBuf,
    },
    /// A file is larger than the stated limit for its kind.
    #[error("{}: {size} bytes is more than the limit of {limit} bytes for {what}", path.display())]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// Its size.
        size: u64,
        /// The limit ([`crate::TilesOptions::max_json_bytes`] or `max_content_bytes`).
        limit: u64,
        /// What kind of file (`tileset JSON`, `subtree`, `tile content`).
        what: &'static str,
    },
    /// An `http(s)` URI: only local files are read.
    #[error("{}: {uri}: remote content not supported (only files inside the tileset's folder are read)", referrer.display())]
    RemoteContent {
        /// The file holding the reference.
        referrer: PathBuf,
        /// The URI.
        uri: String,
    },
    /// A URI that is absolute, leaves the tileset's folder (`..`, or a link pointing out) or is
    /// otherwise unusable (a `data:` URI for tile content, another scheme, bad escapes).
    #[error("{}: {uri}: {problem}", referrer.display())]
    BadUri {
        /// The file holding the reference.
        referrer: PathBuf,
        /// The URI.
        uri: String,
        /// What is wrong with it.
        problem: String,
    },
    /// A tileset JSON file is not valid JSON or lacks a required property.
    #[error("{}: invalid tileset JSON: {problem}", path.display())]
    TilesetJson {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// `asset.version` is not 1.0 or 1.1 (or the legacy 0.0).
    #[error("{}: 3D Tiles version {version} is not supported (1.0 and 1.1 are)", path.display())]
    UnsupportedVersion {
        /// The tileset file.
        path: PathBuf,
        /// The version it declares.
        version: String,
    },
    /// A tileset requires an extension this reader does not implement.
    #[error("{}: requires 3D Tiles extension {extension}, which is not supported", path.display())]
    UnsupportedExtension {
        /// The tileset file.
        path: PathBuf,
        /// The extension.
        extension: String,
    },
    /// A bounding volume array has the wrong length or non-finite / inconsistent numbers.
    #[error("{}: {tile}: bad bounding volume: {problem}", path.display())]
    BoundingVolume {
        /// The tileset file.
        path: PathBuf,
        /// The tile, e.g. `root.children[1]`.
        tile: String,
        /// What is wrong.
        problem: String,
    },
    /// Another problem with a tile: a bad transform, geometric error, refine value or implicit
    /// tiling description.
    #[error("{}: {tile}: {problem}", path.display())]
    BadTile {
        /// The tileset file.
        path: PathBuf,
        /// The tile.
        tile: String,
        /// What is wrong.
        problem: String,
    },
    /// External tilesets that reference each other in a loop (or a tileset itself).
    #[error("external tilesets form a cycle: {}", chain.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(" -> "))]
    CyclicTileset {
        /// The chain of tileset files, ending with the one that closes the loop.
        chain: Vec<PathBuf>,
    },
    /// External tilesets nested deeper than the limit.
    #[error("{}: external tilesets nested more than {limit} deep", path.display())]
    TooDeep {
        /// The tileset that would exceed the limit.
        path: PathBuf,
        /// The limit.
        limit: usize,
    },
    /// A b3dm / i3dm / cmpt / pnts header or body is damaged (lengths out of range, bad magic
    /// or version, truncated file).
    #[error("{}: corrupt {format} tile: {problem}", path.display())]
    CorruptContent {
        /// The content file.
        path: PathBuf,
        /// `b3dm`, `i3dm`, `cmpt`, `glb`.
        format: &'static str,
        /// What is wrong.
        problem: String,
    },
    /// A tile's feature table is damaged: invalid JSON, a required semantic missing, a binary
    /// property past the end of the binary body.
    #[error("{}: {format} feature table: {problem}", path.display())]
    FeatureTable {
        /// The content file.
        path: PathBuf,
        /// `b3dm` or `i3dm`.
        format: &'static str,
        /// What is wrong.
        problem: String,
    },
    /// A `.subtree` file of implicit tiling is damaged or inconsistent (bad header, a
    /// bitstream too short, content available where its tile is not, ...).
    #[error("{}: subtree: {problem}", path.display())]
    Subtree {
        /// The subtree file.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// The glTF model of a tile could not be imported.
    #[error("{}: glTF content: {source}", path.display())]
    Import {
        /// The content file (b3dm, i3dm, glb, ...).
        path: PathBuf,
        /// The importer's error (names the element of the glTF).
        source: ref_import::ImportError,
    },
    /// More tiles selected than [`crate::TilesOptions::max_tiles`] (found before any content
    /// is read).
    #[error(
        "{}: {count} tile contents selected, more than max_tiles = {cap} (raise max_tiles, or select coarser tiles with a larger distance_m or max_sse_px)",
        path.display()
    )]
    TooManyTiles {
        /// The tileset.
        path: PathBuf,
        /// How many were selected when the cap was passed.
        count: usize,
        /// The cap.
        cap: usize,
    },
    /// Traversal visited more tiles than [`crate::TilesOptions::max_visited_tiles`].
    #[error("{}: more than max_visited_tiles = {cap} tiles visited while selecting", path.display())]
    TooManyVisited {
        /// The tileset.
        path: PathBuf,
        /// The cap.
        cap: usize,
    },
    /// The scene grew past [`crate::TilesOptions::max_triangles`].
    #[error("{}: more than max_triangles = {cap} triangles (instances included)", path.display())]
    TooManyTriangles {
        /// The content file that passed the cap.
        path: PathBuf,
        /// The cap.
        cap: usize,
    },
    /// No tile with content was selected (e.g. an `ADD` root without content seen from far).
    #[error("{}: no tile content selected ({visited} tiles visited): nothing to load", path.display())]
    NothingSelected {
        /// The tileset.
        path: PathBuf,
        /// Tiles visited.
        visited: usize,
    },
    /// The assembled scene is inconsistent or empty.
    #[error("{}: {source}", path.display())]
    Scene {
        /// The tileset.
        path: PathBuf,
        /// The structural problem.
        source: ref_scene::SceneError,
    },
    /// A [`crate::TilesOptions`] value is out of range.
    #[error("tiles options: {field}: {problem}")]
    Options {
        /// The field.
        field: &'static str,
        /// What is wrong.
        problem: String,
    },
}

impl TilesError {
    pub(crate) fn corrupt(path: &std::path::Path, format: &'static str, problem: impl Into<String>) -> Self {
        TilesError::CorruptContent { path: path.to_owned(), format, problem: problem.into() }
    }

    pub(crate) fn feature_table(path: &std::path::Path, format: &'static str, problem: impl Into<String>) -> Self {
        TilesError::FeatureTable { path: path.to_owned(), format, problem: problem.into() }
    }

    pub(crate) fn subtree(path: &std::path::Path, problem: impl Into<String>) -> Self {
        TilesError::Subtree { path: path.to_owned(), problem: problem.into() }
    }

    pub(crate) fn bad_tile(path: &std::path::Path, tile: &str, problem: impl Into<String>) -> Self {
        TilesError::BadTile { path: path.to_owned(), tile: tile.to_owned(), problem: problem.into() }
    }
}
