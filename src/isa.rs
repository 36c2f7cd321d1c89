//! Which vector instruction set this build of volley was compiled for.
//!
//! `wide` chooses its instructions from compile-time target features, so the
//! ISA is a property of the build, not of the machine it runs on. Every report
//! prints it, because throughput figures from different ISAs are not comparable.

/// The widest x86 vector ISA enabled at compile time (or `"scalar"` elsewhere).
///
/// One of `"avx512"`, `"avx2"`, `"sse2"`, or, on non-x86 targets, `"neon"` /
/// `"scalar"`.
pub const fn isa() -> &'static str {
    if cfg!(all(target_arch = "x86_64", target_feature = "avx512f")) {
        "avx512"
    } else if cfg!(all(
        any(target_arch = "x86_64", target_arch = "x86"),
        target_feature = "avx2"
    )) {
        "avx2"
    } else if cfg!(all(
        any(target_arch = "x86_64", target_arch = "x86"),
        target_feature = "sse2"
    )) {
        "sse2"
    } else if cfg!(all(target_arch = "aarch64", target_feature = "neon")) {
        "neon"
    } else {
        "scalar"
    }
}

/// The release profile's code generation settings, as `Cargo.toml` and
/// `.cargo/config.toml` set them (a test holds these to those files), so a
/// report says how every row, volley's and its baselines', was compiled.
pub const RELEASE_PROFILE: &str = "opt-level 3, codegen-units 4, lto false, target-cpu native";

/// How this binary was compiled: [`RELEASE_PROFILE`] for an optimized
/// build, else a warning that the figures mean nothing.
pub fn build_profile() -> String {
    if cfg!(debug_assertions) {
        "debug build (debug assertions on): throughput figures are not meaningful".into()
    } else {
        format!("release profile: {RELEASE_PROFILE}")
    }
}

#[cfg(test)]
mod tests {
    /// [`super::RELEASE_PROFILE`] says what `Cargo.toml` and
    /// `.cargo/config.toml` set.
    #[test]
    fn release_profile_matches_the_manifest() {
        let manifest = include_str!("../Cargo.toml");
        let release = manifest
            .split("[profile.release]")
            .nth(1)
            .expect("a release profile")
            .split("\n[")
            .next()
            .unwrap();
        let setting = |key: &str| {
            release
                .lines()
                .find_map(|l| l.strip_prefix(key)?.trim().strip_prefix('='))
                .map(|v| v.trim().trim_matches('"').to_string())
        };
        let config = include_str!("../.cargo/config.toml");
        let cpu = config
            .split("target-cpu=")
            .nth(1)
            .and_then(|r| r.split('"').next())
            .expect("target-cpu in .cargo/config.toml");
        let expected = format!(
            "opt-level {}, codegen-units {}, lto {}, target-cpu {cpu}",
            setting("opt-level").unwrap_or("3".into()),
            setting("codegen-units").expect("codegen-units set"),
            setting("lto").unwrap_or("false".into()),
        );
        assert_eq!(super::RELEASE_PROFILE, expected);
    }

    #[test]
    fn isa_matches_target_features() {
        let isa = super::isa();
        if cfg!(target_feature = "avx512f") {
            assert_eq!(isa, "avx512");
        } else if cfg!(target_feature = "avx2") {
            assert_eq!(isa, "avx2");
        } else {
            assert_ne!(isa, "avx512");
        }
    }
}
