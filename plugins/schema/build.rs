//! Compiles proto/rotorhil.proto with protox (pure Rust) into the descriptor set the crate
//! embeds and the prost message types.

fn main() {
    let proto = "proto/rotorhil.proto";
    println!("cargo:rerun-if-changed={proto}");
    let fds = protox::compile([proto], ["proto"]).unwrap_or_else(|e| panic!("{proto}: {e:?}"));
    let out = std::path::PathBuf::from(std::env::var_os("OUT_DIR").expect("OUT_DIR is set"));
    std::fs::write(
        out.join("rotorhil.fds"),
        prost::Message::encode_to_vec(&fds),
    )
    .expect("writing the descriptor set");
    prost_build::Config::new()
        .compile_fds(fds)
        .unwrap_or_else(|e| panic!("{proto}: generating the message types: {e}"));
}
