//! DDS Security for the node, chosen the ROS 2 way: the `ROS_SECURITY_*` variables name an
//! enclave of an SROS2 keystore, and RustDDS's builtin plugins (authentication by
//! certificates, access control by signed governance and permissions, AES-GCM encryption) then
//! secure the node's participant and everything on it.
//!
//! As rcl reads them:
//! - `ROS_SECURITY_ENABLE=true` (exactly) turns security on; any other value, or none, leaves
//!   it off.
//! - `ROS_SECURITY_KEYSTORE`: the keystore (`scripts/make_keystore.sh` makes one with openssl
//!   in SROS2's layout).
//! - The enclave: `ROS_SECURITY_ENCLAVE_OVERRIDE`, else `--ros-args --enclave /name`, else `/`;
//!   its files are `KEYSTORE/enclaves/<enclave>/{identity_ca.cert.pem, cert.pem, key.pem,
//!   permissions_ca.cert.pem, governance.p7s, permissions.p7s}`.
//! - `ROS_SECURITY_STRATEGY=Enforce`: an enclave that is missing or incomplete is a named error
//!   and the node does not start. Otherwise (`Permissive`, rcl's default) the node starts
//!   unsecured, with a warning that says so.

use std::path::{Path, PathBuf};

/// The files an enclave must hold (RustDDS's ROS default names, which are SROS2's).
pub const ENCLAVE_FILES: [&str; 6] = [
    "identity_ca.cert.pem",
    "cert.pem",
    "key.pem",
    "permissions_ca.cert.pem",
    "governance.p7s",
    "permissions.p7s",
];

/// The enclave a secured participant uses.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Enclave {
    /// Its name, e.g. `/apc`.
    pub name: String,
    /// `KEYSTORE/enclaves/<name>`.
    pub dir: PathBuf,
}

/// What the security variables asked for, before the keystore is looked at.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct SecuritySettings {
    /// `ROS_SECURITY_ENABLE=true`.
    pub enable: bool,
    /// `ROS_SECURITY_KEYSTORE`.
    pub keystore: Option<PathBuf>,
    /// `ROS_SECURITY_ENCLAVE_OVERRIDE`.
    pub enclave_override: Option<String>,
    /// `ROS_SECURITY_STRATEGY=Enforce`.
    pub enforce: bool,
}

impl SecuritySettings {
    /// From the process environment.
    pub fn from_env() -> Self {
        Self::from_lookup(|k| std::env::var(k).ok())
    }

    /// From any lookup of variables (tests use a map: the environment is process-wide).
    pub fn from_lookup(get: impl Fn(&str) -> Option<String>) -> Self {
        let non_empty = |k: &str| get(k).filter(|v| !v.is_empty());
        Self {
            enable: get("ROS_SECURITY_ENABLE").as_deref() == Some("true"),
            keystore: non_empty("ROS_SECURITY_KEYSTORE").map(PathBuf::from),
            enclave_override: non_empty("ROS_SECURITY_ENCLAVE_OVERRIDE"),
            enforce: get("ROS_SECURITY_STRATEGY").as_deref() == Some("Enforce"),
        }
    }

    /// The enclave to secure the participant with, `None` for an unsecured one. `enclave`: the
    /// `--ros-args --enclave` value, if any. Errors name the variable, keystore or file.
    pub fn resolve(&self, enclave: Option<&str>) -> Result<Option<Enclave>, String> {
        if !self.enable {
            if self.enforce {
                return Err(
                    "ROS_SECURITY_STRATEGY=Enforce but ROS_SECURITY_ENABLE is not `true`: \
                     refusing to start unsecured"
                        .into(),
                );
            }
            return Ok(None);
        }
        let name = self
            .enclave_override
            .clone()
            .or_else(|| enclave.map(String::from))
            .unwrap_or_else(|| "/".into());
        let found = self.find(&name);
        match found {
            Ok(e) => Ok(Some(e)),
            Err(why) if self.enforce => Err(format!("{why} (ROS_SECURITY_STRATEGY=Enforce)")),
            Err(why) => {
                tracing::warn!(
                    "{why}: starting UNSECURED (ROS_SECURITY_STRATEGY is not Enforce); anyone on \
                     the domain can publish to this node and read its commands"
                );
                Ok(None)
            }
        }
    }

    fn find(&self, name: &str) -> Result<Enclave, String> {
        if !name.starts_with('/') {
            return Err(format!("enclave `{name}` must be absolute, like /apc"));
        }
        let keystore = self.keystore.as_ref().ok_or(
            "ROS_SECURITY_ENABLE=true but ROS_SECURITY_KEYSTORE is not set: no keystore to read",
        )?;
        let dir = keystore.join("enclaves").join(name.trim_start_matches('/'));
        if !dir.is_dir() {
            return Err(format!(
                "enclave {name}: {} is not a directory of keystore {}",
                dir.display(),
                keystore.display()
            ));
        }
        let missing: Vec<&str> = ENCLAVE_FILES
            .iter()
            .copied()
            .filter(|f| !dir.join(f).is_file())
            .collect();
        if !missing.is_empty() {
            return Err(format!(
                "enclave {name} in {} lacks {}",
                dir.display(),
                missing.join(", ")
            ));
        }
        Ok(Enclave {
            name: name.into(),
            dir,
        })
    }
}

/// Context options for `domain`, secured with `enclave` when given.
pub fn context_options(domain: u16, enclave: Option<&Enclave>) -> ros2_client::ContextOptions {
    let options = ros2_client::ContextOptions::new().domain_id(domain);
    match enclave {
        Some(e) => secure(options, &e.dir),
        None => options,
    }
}

#[cfg(feature = "security")]
fn secure(options: ros2_client::ContextOptions, dir: &Path) -> ros2_client::ContextOptions {
    // SROS2 keys are unencrypted; RustDDS does not read a password-protected key either.
    options.enable_security(dir, String::new())
}

#[cfg(not(feature = "security"))]
fn secure(options: ros2_client::ContextOptions, dir: &Path) -> ros2_client::ContextOptions {
    tracing::error!(
        "{}: this build has no DDS Security (built without the `security` feature); unsecured",
        dir.display()
    );
    options
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn settings(vars: &[(&str, &str)]) -> SecuritySettings {
        let map: HashMap<String, String> = vars
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        SecuritySettings::from_lookup(|k| map.get(k).cloned())
    }

    fn keystore(enclave: &str, files: &[&str]) -> tempfile::TempDir {
        let ks = tempfile::tempdir().unwrap();
        let dir = ks.path().join("enclaves").join(enclave);
        std::fs::create_dir_all(&dir).unwrap();
        for f in files {
            std::fs::write(dir.join(f), "x").unwrap();
        }
        ks
    }

    #[test]
    fn off_unless_enable_is_exactly_true() {
        for v in ["", "1", "TRUE", "yes"] {
            assert_eq!(
                settings(&[("ROS_SECURITY_ENABLE", v)]).resolve(None),
                Ok(None)
            );
        }
        let err = settings(&[("ROS_SECURITY_STRATEGY", "Enforce")])
            .resolve(None)
            .unwrap_err();
        assert!(err.contains("ROS_SECURITY_ENABLE"), "{err}");
    }

    #[test]
    fn the_enclave_comes_from_the_override_then_ros_args_then_root() {
        let ks = keystore("apc", &ENCLAVE_FILES);
        let root = ks.path().to_str().unwrap();
        let s = settings(&[
            ("ROS_SECURITY_ENABLE", "true"),
            ("ROS_SECURITY_KEYSTORE", root),
        ]);
        let e = s.resolve(Some("/apc")).unwrap().unwrap();
        assert_eq!(
            (e.name.as_str(), e.dir.clone()),
            ("/apc", ks.path().join("enclaves/apc"))
        );
        // no enclave named: `/`, which this keystore lacks; permissive starts unsecured
        assert_eq!(s.resolve(None), Ok(None));
        let o = settings(&[
            ("ROS_SECURITY_ENABLE", "true"),
            ("ROS_SECURITY_KEYSTORE", root),
            ("ROS_SECURITY_ENCLAVE_OVERRIDE", "/apc"),
        ]);
        assert_eq!(o.resolve(Some("/other")).unwrap().unwrap().name, "/apc");
    }

    #[test]
    fn enforce_refuses_a_missing_keystore_enclave_or_file_by_name() {
        let enforce = |extra: &[(&str, &str)]| {
            let mut v = vec![
                ("ROS_SECURITY_ENABLE", "true"),
                ("ROS_SECURITY_STRATEGY", "Enforce"),
            ];
            v.extend_from_slice(extra);
            settings(&v)
        };
        let err = enforce(&[]).resolve(Some("/apc")).unwrap_err();
        assert!(
            err.contains("ROS_SECURITY_KEYSTORE") && err.contains("Enforce"),
            "{err}"
        );
        let ks = keystore("apc", &ENCLAVE_FILES[..4]);
        let root = ks.path().to_str().unwrap();
        let err = enforce(&[("ROS_SECURITY_KEYSTORE", root)])
            .resolve(Some("/apc"))
            .unwrap_err();
        assert!(err.contains("governance.p7s, permissions.p7s"), "{err}");
        let err = enforce(&[("ROS_SECURITY_KEYSTORE", root)])
            .resolve(Some("/robot"))
            .unwrap_err();
        assert!(
            err.contains("enclave /robot") && err.contains("not a directory"),
            "{err}"
        );
        let err = enforce(&[("ROS_SECURITY_KEYSTORE", root)])
            .resolve(Some("apc"))
            .unwrap_err();
        assert!(err.contains("absolute"), "{err}");
    }
}
