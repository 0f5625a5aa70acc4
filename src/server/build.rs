//! Compiles `api/latentpick.proto` with protox (pure Rust: no protoc needed).

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let api = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../api");
    let proto = api.join("latentpick.proto");
    println!("cargo:rerun-if-changed={}", proto.display());
    let descriptors = protox::compile([&proto], [&api])?;
    tonic_prost_build::configure().build_client(true).build_server(true).compile_fds(descriptors)?;
    Ok(())
}
