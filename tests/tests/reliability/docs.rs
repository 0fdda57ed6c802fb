//! `docs/reliability.md` names, per fault, the tests that inject it. This check keeps the
//! table honest: every test named there (in backticks, as `path::to::test_name` or
//! `file.rs: test_name`) must exist as a `fn test_name` in the file or crate it names.

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        if p.is_dir() {
            if name != "target" && !name.starts_with('.') {
                rust_files(&p, out);
            }
        } else if name.ends_with(".rs") {
            out.push(p);
        }
    }
}

/// The test references of the document: `(file, test name)` for every backticked
/// `some/file.rs: name`, and `(crate folder, name)` for every backticked
/// `crate::…::tests::name` (or `crate::…::x_tests::name`).
fn references(doc: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    for (i, chunk) in doc.split('`').enumerate() {
        if i % 2 == 0 {
            continue;
        }
        if let Some((file, name)) = chunk.split_once(".rs: ") {
            out.push((format!("{file}.rs"), name.trim().to_string()));
        } else if chunk.contains("::") && !chunk.contains(' ') {
            let parts: Vec<&str> = chunk.split("::").collect();
            let krate = parts[0];
            let name = parts[parts.len() - 1];
            let folder = match krate {
                "hips" => "hips",
                "vision" => "vision",
                "drivers" => "drivers",
                "mock_hw" => "mock_hw",
                "hips_bin" => "bin",
                _ => continue,
            };
            // A unit test lives in a `tests` module or a `*_tests` file; other paths are
            // items (types, functions, modules) named in the prose.
            let in_tests = parts[1..parts.len() - 1]
                .iter()
                .any(|m| *m == "tests" || m.ends_with("_tests"));
            if in_tests {
                out.push((folder.to_string(), name.to_string()));
            }
        }
    }
    out
}

#[test]
fn every_test_named_in_docs_reliability_exists() {
    let doc = std::fs::read_to_string(root().join("docs/reliability.md")).unwrap();
    let refs = references(&doc);
    assert!(
        refs.len() >= 30,
        "only {} test references found",
        refs.len()
    );
    let mut missing = Vec::new();
    for (place, name) in &refs {
        let mut files = Vec::new();
        let p = root().join(place);
        if p.is_file() {
            files.push(p);
        } else {
            rust_files(&p, &mut files);
        }
        assert!(
            !files.is_empty(),
            "docs/reliability.md names `{place}`, which does not exist"
        );
        let needle = format!("fn {name}(");
        let found = files
            .iter()
            .any(|f| std::fs::read_to_string(f).is_ok_and(|s| s.contains(&needle)));
        if !found {
            missing.push(format!("{place}: {name}"));
        }
    }
    assert!(
        missing.is_empty(),
        "tests named in docs/reliability.md but not found: {missing:#?}"
    );
}

#[test]
fn the_reference_reader_finds_both_forms() {
    let refs = references(
        "| a | `hips::dataset::tests::a_line_cut` | `drivers/tests/x.rs: lost_port`, `not code`, \
         `hips::dataset::read_dataset`, `drivers::camera::pairing_tests::stalled` |",
    );
    assert_eq!(
        refs,
        vec![
            ("hips".to_string(), "a_line_cut".to_string()),
            ("drivers/tests/x.rs".to_string(), "lost_port".to_string()),
            ("drivers".to_string(), "stalled".to_string()),
        ]
    );
}
