//! File reading with the path in every error.

use std::path::Path;

use crate::error::Error;

pub(crate) fn read(path: &Path) -> Result<Vec<u8>, Error> {
    ref_files::read_regular(path, ref_files::MAX_CHECKPOINT_BYTES).map_err(|e| Error::io(path, e))
}
