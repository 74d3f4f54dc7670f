//! rt-core
