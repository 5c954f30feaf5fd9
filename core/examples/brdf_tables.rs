//! Writes `src/brdf_tables.bin`, the GGX albedo tables that `brdf.rs` stores instead of
//! computing them at the first render (see `STORED_TABLES` there).
//!
//! `cargo run --release --example brdf_tables`

fn main() -> std::io::Result<()> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/brdf_tables.bin");
    let bytes = lightcuts_core::brdf::computed_table_bytes();
    std::fs::write(&path, &bytes)?;
    println!("{}: {} bytes", path.display(), bytes.len());
    Ok(())
}
