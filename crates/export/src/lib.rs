//! hifihead-export: see ARCHITECTURE.md. (Skeleton: filled in by its issue.)
