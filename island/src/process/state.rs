//! An island's saved state in the run directory: written after a checkpoint generation
//! (`island-<n>-<g>.state`, beside and renamed into place) for the coordinator to compose its
//! checkpoint, and read back on a resume (`island-<n>.resume`, which the coordinator wrote).

use super::IslandError;
use crate::{Island, IslandSpec};

/// The saved state island `id` resumes from, checked to be this island's, of these settings.
pub(super) fn load(spec: &IslandSpec, id: u32) -> Result<Island, IslandError> {
    let dir = spec
        .state_dir
        .as_deref()
        .unwrap_or(std::path::Path::new("."));
    let path = crate::spec::resume_file(dir, id);
    let bad = |why: String| IslandError::Resume {
        path: path.clone(),
        why,
    };
    let bytes = std::fs::read(&path).map_err(|e| bad(e.to_string()))?;
    let island: Island = postcard::from_bytes(&bytes).map_err(|e| bad(e.to_string()))?;
    if island.id() != id
        || *island.params() != spec.search.ga
        || island.genes() != spec.search.genes
    {
        return Err(bad(format!(
            "the state of island {} with other settings, for island {id}",
            island.id()
        )));
    }
    Ok(island)
}

/// Writes island `id`'s state after generation `g` into `dir`, beside and renamed into place;
/// the error names the file and says why.
pub(super) fn save(dir: &std::path::Path, id: u32, g: u64, island: &Island) -> Result<(), String> {
    let path = crate::spec::saved_state_file(dir, id, g);
    let tmp = path.with_extension("tmp");
    postcard::to_stdvec(island)
        .map_err(|e| e.to_string())
        .and_then(|bytes| {
            std::fs::write(&tmp, bytes)
                .and_then(|()| std::fs::rename(&tmp, &path))
                .map_err(|e| e.to_string())
        })
        .map_err(|e| format!("{}: {e}", path.display()))
}
