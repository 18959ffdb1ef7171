//! QP backends (issue 3).
