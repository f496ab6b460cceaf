//! What `n2p graph watch` watches: the graph file and every file it reads, by content.

use std::path::Path;
use std::time::SystemTime;

use n2p_engine::Digest;
use n2p_engine::plan::Planner;

/// The graph file's stamp and those of the files it reads (the graph files it uses included).
pub(crate) fn watched_stamps(graph: &Path, planner: &Planner) -> Vec<Option<(SystemTime, u64, Digest)>> {
    let mut stamps = vec![file_stamp(graph)];
    stamps.extend(planner.loaded_files().iter().map(|f| file_stamp(Path::new(&f.name))));
    stamps
}

fn file_stamp(path: &Path) -> Option<(SystemTime, u64, Digest)> {
    let meta = std::fs::metadata(path).ok()?;
    let bytes = std::fs::read(path).ok()?;
    Some((meta.modified().ok()?, meta.len(), Digest::of(&bytes)))
}
