//! Finding and removing what a domain leaves behind: records of dead nodes (processes killed
//! before they could clean up) and files carrying the domain's prefix.

use std::path::{Path, PathBuf};

use balance_types::Domain;
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;

use crate::port::{domain_config, IpcError};

/// Where iceoryx2 puts files: POSIX shared memory and its root directory.
const FILE_ROOTS: [&str; 2] = ["/dev/shm", "/tmp/iceoryx2"];

/// A node of a domain as listed by iceoryx2.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeInfo {
    pub name: String,
    pub pid: i32,
    pub alive: bool,
}

/// Lists the nodes of `domain`.
pub fn list_nodes(domain: &Domain) -> Result<Vec<NodeInfo>, IpcError> {
    let config = domain_config(domain)?;
    let mut nodes = Vec::new();
    Node::<ipc::Service>::list(&config, |state| {
        let (details, alive) = match &state {
            NodeState::Alive(view) => (view.details().clone(), true),
            NodeState::Dead(view) => (view.details().clone(), false),
            _ => (None, false),
        };
        if let Some(d) = details {
            nodes.push(NodeInfo {
                name: d.name().to_string(),
                pid: d.process_id().value(),
                alive,
            });
        }
        CallbackProgression::Continue
    })
    .map_err(|e| IpcError::Iceoryx {
        context: format!("cannot list nodes of domain {domain}"),
        detail: format!("{e:?}"),
    })?;
    nodes.sort_by(|a, b| (&a.name, a.pid).cmp(&(&b.name, b.pid)));
    Ok(nodes)
}

/// Removes the records and ports of the domain's dead nodes; returns how many it removed.
pub fn remove_dead_nodes(domain: &Domain) -> Result<usize, IpcError> {
    let config = domain_config(domain)?;
    let mut dead = Vec::new();
    Node::<ipc::Service>::list(&config, |state| {
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    })
    .map_err(|e| IpcError::Iceoryx {
        context: format!("cannot list nodes of domain {domain}"),
        detail: format!("{e:?}"),
    })?;
    let mut removed = 0;
    for view in dead {
        if view.try_remove_stale_resources().is_ok() {
            removed += 1;
        }
    }
    Ok(removed)
}

/// iceoryx2 0.10 creates a domain's node-counter segment (`…global_mgmt` in /dev/shm) with
/// global read-write access (0666) on purpose, for multi-user setups; our domains belong to
/// one user, so every process that joins makes it owner-only again (SECURITY.md). The window
/// between its creation and this call is the only time another user could open it.
pub fn restrict_global_segments(domain: &Domain) {
    use std::os::unix::fs::PermissionsExt;
    let prefix = domain.file_prefix();
    let Ok(entries) = std::fs::read_dir("/dev/shm") else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if name.starts_with(&prefix) && name.ends_with("global_mgmt") {
            let _ = std::fs::set_permissions(entry.path(), std::fs::Permissions::from_mode(0o600));
        }
    }
}

/// Every file under iceoryx2's roots whose name carries the domain's prefix.
pub fn leftover_files(domain: &Domain) -> Vec<PathBuf> {
    let prefix = domain.file_prefix();
    let mut found = Vec::new();
    for root in FILE_ROOTS {
        collect(Path::new(root), &prefix, &mut found);
    }
    found.sort();
    found
}

fn collect(dir: &Path, prefix: &str, found: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        let name = entry.file_name();
        if name.to_string_lossy().starts_with(prefix) {
            found.push(path);
        } else if entry.file_type().map(|t| t.is_dir()).unwrap_or(false) {
            collect(&path, prefix, found);
        }
    }
}

/// What [`clean_domain`] removed.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Cleaned {
    /// Records of dead nodes (processes killed before they could clean up) removed, with
    /// their ports.
    pub dead_nodes: usize,
    /// Files with the domain's prefix removed (only once no node of the domain lives).
    pub files: Vec<PathBuf>,
}

impl Cleaned {
    pub fn is_empty(&self) -> bool {
        self.dead_nodes == 0 && self.files.is_empty()
    }
}

/// Removes dead nodes, then, if no node of the domain is alive any more, every file left
/// with the domain's prefix.
pub fn clean_domain(domain: &Domain) -> Result<Cleaned, IpcError> {
    let dead_nodes = remove_dead_nodes(domain)?;
    if list_nodes(domain)?.iter().any(|n| n.alive) {
        return Ok(Cleaned {
            dead_nodes,
            files: Vec::new(),
        });
    }
    let mut files = Vec::new();
    for file in leftover_files(domain) {
        let ok = if file.is_dir() {
            std::fs::remove_dir_all(&file)
        } else {
            std::fs::remove_file(&file)
        };
        if ok.is_ok() {
            files.push(file);
        }
    }
    Ok(Cleaned { dead_nodes, files })
}
