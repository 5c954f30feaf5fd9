//! The module layers of `lib.rs`, checked on the sources: a module may name (`crate::x`)
//! only modules of lower layers, so the crate has no import cycle. Unit tests (from the
//! file's `#[cfg(test)]` on) are exempt: they exercise layers together.

/// Layers, lowest first; modules of one layer may not use each other either.
const LAYERS: &[&[&str]] = &[
    &["vec3", "sampler"],
    &["geometry", "shapes", "texture", "environment", "surface", "camera"],
    &["lights"],
    &["brdf", "emitter"],
    &["shading"],
    &["bounds"],
    &["light_tree", "wavefront"],
    &["emitter_hits"],
    &["cut", "reference", "stochastic"],
    &["reconstruction"],
    &["python"],
];

/// The files of `python/`, lowest first (`super::x` and `crate::python::x` between them).
const PYTHON_LAYERS: &[&[&str]] = &[
    &["arrays", "pool"],
    &["lights", "emitters", "input", "surface", "camera"],
    &["tree"],
    &["integrator"],
    &["reconstruction"],
    &["mod"],
];

fn layer(layers: &[&[&str]], name: &str) -> Option<usize> {
    layers.iter().position(|l| l.contains(&name))
}

/// The code of a file without its unit tests and comments.
fn code(path: &std::path::Path) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let body = match text.find("#[cfg(test)]\nmod tests") {
        Some(i) => &text[..i],
        None => &text[..],
    };
    body.lines().map(|l| l.split("//").next().unwrap_or("")).collect::<Vec<_>>().join("\n")
}

/// The identifiers that follow each `prefix` in `code`.
fn names_after<'a>(code: &'a str, prefix: &str) -> Vec<&'a str> {
    let mut out = Vec::new();
    let mut rest = code;
    while let Some(i) = rest.find(prefix) {
        rest = &rest[i + prefix.len()..];
        let end = rest.find(|c: char| !(c.is_alphanumeric() || c == '_')).unwrap_or(rest.len());
        out.push(&rest[..end]);
    }
    out
}

fn check(layers: &[&[&str]], module: &str, used: &[&str], errors: &mut Vec<String>) {
    let Some(own) = layer(layers, module) else {
        errors.push(format!("module `{module}` is not in a layer (src/layers.rs)"));
        return;
    };
    for &u in used {
        match layer(layers, u) {
            _ if u == module => {}
            Some(l) if l < own => {}
            Some(_) => errors.push(format!("`{module}` uses `{u}`, which is not in a lower layer")),
            None if u.is_empty() => {
                errors.push(format!("`{module}`: name one module per `use crate::` (no `crate::{{..}}`)"))
            }
            None => errors.push(format!("`{module}` uses `{u}`, which is not in a layer")),
        }
    }
}

#[test]
fn modules_use_only_lower_layers() {
    let src = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut errors = Vec::new();
    let mut seen = 0;
    for entry in std::fs::read_dir(&src).unwrap() {
        let path = entry.unwrap().path();
        let Some(name) = path.file_stem().and_then(|s| s.to_str()) else { continue };
        if path.extension().is_some_and(|e| e == "rs") && !matches!(name, "lib" | "layers") {
            check(LAYERS, name, &names_after(&code(&path), "crate::"), &mut errors);
            seen += 1;
        }
    }
    let py = src.join("python");
    for entry in std::fs::read_dir(&py).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_stem().and_then(|s| s.to_str()).unwrap().to_string();
        let code = code(&path);
        // The core below: any module (python is the top layer).
        let core: Vec<&str> = names_after(&code, "crate::").into_iter().filter(|&u| u != "python").collect();
        check(LAYERS, "python", &core, &mut errors);
        let mut own = names_after(&code, "crate::python::");
        own.extend(names_after(&code, "super::"));
        check(PYTHON_LAYERS, &name, &own, &mut errors);
        seen += 1;
    }
    assert!(seen >= 15, "found only {seen} source files");
    assert!(errors.is_empty(), "layer violations:\n{}", errors.join("\n"));
}
