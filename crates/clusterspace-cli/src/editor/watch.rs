//! Hot reload: watching a scene file and re-reading it when it changes on disk, keeping
//! the last good scene when the new text has errors.

use std::path::{Path, PathBuf};
use std::time::SystemTime;

use clusterspace::scene::{Scene, SceneErrors, load_scene};

/// What a poll of a [`SceneWatcher`] found.
#[derive(Debug)]
pub enum SceneChange {
    /// The file changed and reads as a good scene.
    Reloaded(Box<Scene>),
    /// The file changed but has errors; the last good scene stays in use.
    Failed(SceneErrors),
}

/// Watches one scene file by its modification time.
#[derive(Debug, Clone)]
pub struct SceneWatcher {
    path: PathBuf,
    last_modified: Option<SystemTime>,
}

impl SceneWatcher {
    /// Watches `path`, taking its current contents as already loaded.
    pub fn new(path: &Path) -> Self {
        Self {
            path: path.to_path_buf(),
            last_modified: Self::modified(path),
        }
    }

    fn modified(path: &Path) -> Option<SystemTime> {
        std::fs::metadata(path).and_then(|m| m.modified()).ok()
    }

    /// The watched file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Notes the file's current state as loaded (after the app saved it itself).
    pub fn mark_current(&mut self) {
        self.last_modified = Self::modified(&self.path);
    }

    /// Re-reads the file if it changed since the last poll.
    pub fn poll(&mut self) -> Option<SceneChange> {
        let modified = Self::modified(&self.path);
        if modified == self.last_modified {
            return None;
        }
        self.last_modified = modified;
        Some(match load_scene(&self.path) {
            Ok(scene) => SceneChange::Reloaded(Box::new(scene)),
            Err(errors) => SceneChange::Failed(errors),
        })
    }
}
