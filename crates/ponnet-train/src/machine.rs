//! The machine a figure was measured on, in words, for reports and plot titles.

/// The CPU's model name, its widest x86 vector extension and the threads this process may
/// use, e.g. `AMD EPYC (AVX-512), 2 threads`; `unknown CPU` where `/proc/cpuinfo` is absent.
pub fn describe() -> String {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let field = |name: &str| {
        info.lines()
            .find(|l| l.starts_with(name))
            .and_then(|l| l.split_once(':'))
            .map(|(_, v)| v.trim().to_string())
    };
    let model = field("model name").unwrap_or_else(|| "unknown CPU".into());
    let flags = field("flags").unwrap_or_default();
    let has = |f: &str| flags.split_whitespace().any(|x| x == f);
    let isa = if has("avx512f") {
        " (AVX-512)"
    } else if has("avx2") {
        " (AVX2)"
    } else {
        ""
    };
    format!("{model}{isa}, {threads} threads")
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_description_names_the_threads() {
        let d = super::describe();
        let threads = std::thread::available_parallelism().unwrap().get();
        assert!(d.ends_with(&format!(", {threads} threads")), "{d}");
        assert!(!d.starts_with(','), "{d}");
    }
}
