//! What the trainer window remembers between runs: the last trainee, in
//! `$XDG_CONFIG_HOME/clem/trainer.json` (else `$HOME/.config/clem/trainer.json`).
//!
//! A missing file is the defaults; a file that cannot be read or parsed is reported in one
//! line and the defaults used (the window still opens); saving writes a temporary file beside
//! it and renames it over, so a crash never leaves half a file.

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use std::ffi::OsStr;
use std::path::{Path, PathBuf};

/// The settings file's name inside the `clem` configuration folder.
pub const SETTINGS_FILE: &str = "trainer.json";

/// What the window remembers.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Settings {
    /// The trainee last named in the window (or by `--trainee`).
    #[serde(default)]
    pub trainee: Option<String>,
}

/// The settings file for these `XDG_CONFIG_HOME` and `HOME` values.
pub fn settings_path(xdg_config_home: Option<&OsStr>, home: Option<&OsStr>) -> Result<PathBuf> {
    let set = |v: Option<&OsStr>| v.filter(|v| !v.is_empty()).map(PathBuf::from);
    if let Some(dir) = set(xdg_config_home) {
        return Ok(dir.join("clem").join(SETTINGS_FILE));
    }
    if let Some(home) = set(home) {
        return Ok(home.join(".config").join("clem").join(SETTINGS_FILE));
    }
    bail!("neither XDG_CONFIG_HOME nor HOME is set: the trainer cannot remember its trainee")
}

/// The settings file of this process's environment.
pub fn default_settings_path() -> Result<PathBuf> {
    settings_path(
        std::env::var_os("XDG_CONFIG_HOME").as_deref(),
        std::env::var_os("HOME").as_deref(),
    )
}

impl Settings {
    /// The settings in `path` (the defaults when it does not exist).
    pub fn load(path: &Path) -> Result<Self> {
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Self::default()),
            Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
        };
        serde_json::from_str(&text)
            .with_context(|| format!("{}: not the trainer's settings", path.display()))
    }

    /// Writes the settings to `path` (its folder created), atomically.
    pub fn save(&self, path: &Path) -> Result<()> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
        }
        let temp = path.with_extension("json.tmp");
        let text = serde_json::to_string_pretty(self).context("cannot serialise the settings")?;
        std::fs::write(&temp, text + "\n")
            .and_then(|()| std::fs::rename(&temp, path))
            .with_context(|| format!("cannot write {}", path.display()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_path_follows_xdg_then_home() {
        let p = settings_path(Some(OsStr::new("/x/cfg")), Some(OsStr::new("/home/a"))).unwrap();
        assert_eq!(p, Path::new("/x/cfg/clem/trainer.json"));
        let p = settings_path(Some(OsStr::new("")), Some(OsStr::new("/home/a"))).unwrap();
        assert_eq!(p, Path::new("/home/a/.config/clem/trainer.json"));
        assert!(settings_path(None, None).is_err());
    }

    #[test]
    fn settings_round_trip_through_the_file() {
        let dir = std::env::temp_dir().join(format!("clem-settings-{}", std::process::id()));
        let path = dir.join("clem").join(SETTINGS_FILE);
        assert_eq!(Settings::load(&path).unwrap(), Settings::default());
        let s = Settings {
            trainee: Some("Ann Lee".to_owned()),
        };
        s.save(&path).unwrap();
        assert_eq!(Settings::load(&path).unwrap(), s);
        std::fs::write(&path, "not json").unwrap();
        let e = Settings::load(&path).unwrap_err().to_string();
        assert!(e.contains("trainer.json") && !e.contains('\n'), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
