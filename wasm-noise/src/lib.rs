//! Placeholder: the WebAssembly noise-model sandbox lands with its own issue (see README.md).
