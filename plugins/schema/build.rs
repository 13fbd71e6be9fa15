//! Compiles proto/rotorhil.proto and proto/keyframe.proto with protox (pure Rust) into the
//! descriptor sets the crate embeds (one per file, each with what it imports) and the prost
//! message types.

fn main() {
    let out = std::path::PathBuf::from(std::env::var_os("OUT_DIR").expect("OUT_DIR is set"));
    let compile = |proto: &str| {
        println!("cargo:rerun-if-changed={proto}");
        protox::compile([proto], ["proto"]).unwrap_or_else(|e| panic!("{proto}: {e:?}"))
    };
    let fds = compile("proto/rotorhil.proto");
    std::fs::write(
        out.join("rotorhil.fds"),
        prost::Message::encode_to_vec(&fds),
    )
    .expect("writing the descriptor set");
    // The keyframe's set holds rotorhil.proto too (it imports it): the types of both files.
    let keyframe = compile("proto/keyframe.proto");
    std::fs::write(
        out.join("keyframe.fds"),
        prost::Message::encode_to_vec(&keyframe),
    )
    .expect("writing the keyframe descriptor set");
    prost_build::Config::new()
        .compile_fds(keyframe)
        .unwrap_or_else(|e| panic!("generating the message types: {e}"));
}
