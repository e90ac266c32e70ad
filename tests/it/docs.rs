//! The documents a new user reads first: README starts with the two
//! commands, its links resolve, and ARCHITECTURE.md maps every module.

use std::path::Path;

fn read(name: &str) -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

#[test]
fn readme_starts_with_the_demo_and_test_commands_and_its_links_resolve() {
    let readme = read("README.md");
    let first_block: Vec<&str> =
        readme.split("```").nth(1).expect("a code block").lines().filter(|l| !l.trim().is_empty()).collect();
    assert!(first_block.get(1).is_some_and(|l| l.starts_with("scripts/demo")), "{first_block:?}");
    assert!(first_block.get(2).is_some_and(|l| l.starts_with("scripts/test")), "{first_block:?}");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for link in readme.split("](").skip(1).filter_map(|s| s.split(')').next()) {
        if !link.starts_with("http") {
            assert!(root.join(link).exists(), "README links to {link}, which does not exist");
        }
    }
}

#[test]
fn architecture_and_the_crate_doc_name_every_module_once_in_the_layer_order() {
    let arch = read("ARCHITECTURE.md");
    let lib = read("src/lib.rs");
    let layers = arch.lines().find(|l| l.contains("modules in layer order")).expect("a layer-order line");
    let crate_doc: String = lib.lines().filter_map(|l| l.strip_prefix("//!")).collect::<Vec<_>>().join(" ");
    for module in lib.lines().filter_map(|l| l.strip_prefix("pub mod ")).map(|m| m.trim_end_matches(';')) {
        let section = format!("### `{module}`\n");
        assert_eq!(arch.matches(&section).count(), 1, "ARCHITECTURE.md needs exactly one section for `{module}`");
        assert!(layers.contains(&format!("`{module}`")), "the layer order in ARCHITECTURE.md leaves out `{module}`");
        assert!(crate_doc.contains(&format!("`{module}`")), "the doc of src/lib.rs leaves out `{module}`");
    }
}
