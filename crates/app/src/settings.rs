//! What the trainer window remembers between runs: the last trainee, in
//! `$XDG_CONFIG_HOME/clem/trainer.json` (else `$HOME/.config/clem/trainer.json`).
//!
//! A missing file is the defaults; a file that cannot be read or parsed is reported in one
//! line and the defaults used (the window still opens); saving writes a temporary file beside
//! it and renames it over, so a crash never leaves half a file.

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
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

/// The settings file: `clem/trainer.json` in the user's configuration folder as the `dirs`
/// crate finds it (`$XDG_CONFIG_HOME`, else `$HOME/.config`, on Linux).
///
/// # Errors
/// When the platform gives no configuration folder (on Linux: neither variable set).
pub fn default_settings_path() -> Result<PathBuf> {
    let Some(dir) = dirs::config_dir() else {
        bail!("neither XDG_CONFIG_HOME nor HOME is set: the trainer cannot remember its trainee")
    };
    Ok(dir.join("clem").join(SETTINGS_FILE))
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
        // What the module docs promise, under this process's environment.
        let var = |name| std::env::var_os(name).filter(|v| !v.is_empty());
        let expected = match (var("XDG_CONFIG_HOME"), var("HOME")) {
            (Some(xdg), _) if Path::new(&xdg).is_absolute() => Some(PathBuf::from(xdg)),
            (_, Some(home)) => Some(PathBuf::from(home).join(".config")),
            _ => None,
        };
        match (expected, default_settings_path()) {
            (Some(dir), Ok(p)) => assert_eq!(p, dir.join("clem").join(SETTINGS_FILE)),
            (None, Err(e)) => assert!(e.to_string().contains("HOME"), "{e}"),
            (expected, got) => panic!("expected under {expected:?}, got {got:?}"),
        }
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
