//! Error classes of the `copa` binary and their exit codes.

/// Exit code for input that cannot be used (a bad file, a bad flag value).
pub const EXIT_BAD_INPUT: u8 = 2;
/// Exit code when the input was fine but no feasible answer exists (a solver or planner outcome).
pub const EXIT_INFEASIBLE: u8 = 3;
/// Exit code when an external provider (a VLM service) failed.
pub const EXIT_PROVIDER: u8 = 4;

/// An error in the user's input: reported with exit code 2.
#[derive(Debug)]
pub struct BadInput(pub anyhow::Error);

/// No feasible answer: reported with exit code 3.
#[derive(Debug)]
pub struct Infeasible(pub anyhow::Error);

/// An external provider failed: reported with exit code 4.
#[derive(Debug)]
pub struct ProviderFailure(pub anyhow::Error);

/// An error and its causes, joined by `: `, each cause left out when the text before it already
/// says it (errors such as "FILE: OS ERROR" name their source in their own message).
pub fn message(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let s = cause.to_string();
        if out.contains(&s) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&s);
    }
    out
}

macro_rules! wrapper {
    ($t:ty) => {
        impl std::fmt::Display for $t {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(&message(&self.0))
            }
        }
        impl std::error::Error for $t {}
    };
}
wrapper!(BadInput);
wrapper!(Infeasible);
wrapper!(ProviderFailure);

/// Marks an error as bad input.
pub fn bad(e: impl Into<anyhow::Error>) -> anyhow::Error {
    anyhow::Error::new(BadInput(e.into()))
}

/// Marks an error as "no feasible answer".
pub fn infeasible(e: impl Into<anyhow::Error>) -> anyhow::Error {
    anyhow::Error::new(Infeasible(e.into()))
}

/// Marks an error as a provider failure.
pub fn provider(e: impl Into<anyhow::Error>) -> anyhow::Error {
    anyhow::Error::new(ProviderFailure(e.into()))
}

/// The exit code for an error.
pub fn code(e: &anyhow::Error) -> u8 {
    if e.downcast_ref::<BadInput>().is_some() {
        EXIT_BAD_INPUT
    } else if e.downcast_ref::<Infeasible>().is_some() {
        EXIT_INFEASIBLE
    } else if e.downcast_ref::<ProviderFailure>().is_some() {
        EXIT_PROVIDER
    } else {
        1
    }
}
