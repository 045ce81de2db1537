// Compile the firmware team's C99 reference exactly as they would: strict, warnings as errors.
fn main() {
    println!("cargo:rerun-if-changed=../c/endobridge_protocol.c");
    println!("cargo:rerun-if-changed=../c/endobridge_protocol.h");
    cc::Build::new()
        .file("../c/endobridge_protocol.c")
        .flag("-std=c99")
        .flag("-pedantic")
        .warnings(true)
        .extra_warnings(true)
        .warnings_into_errors(true)
        .compile("endobridge_protocol_c");
}
