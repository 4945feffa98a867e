//! What every bench binary does with `-h`/`--help` and with a flag it does not know.

/// For `-h` or `--help`, prints `usage` and exits with success; for anything else, the error
/// that names `flag` and shows `usage`.
pub fn not_a_flag(flag: &str, usage: &str) -> anyhow::Error {
    if matches!(flag, "-h" | "--help") {
        println!("{usage}");
        std::process::exit(0);
    }
    anyhow::anyhow!("unknown flag {flag}\n{usage}")
}

#[cfg(test)]
mod tests {
    #[test]
    fn an_unknown_flag_is_named_with_the_usage() {
        let e = super::not_a_flag("--sped", "usage: x [--speed X]").to_string();
        assert!(e.contains("unknown flag --sped") && e.contains("usage: x [--speed X]"), "{e}");
    }
}
