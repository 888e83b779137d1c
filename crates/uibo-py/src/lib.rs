//! Python bindings for uibo (in progress).
