// Signing in: asks the server who the browser is (GET /api/v1/whoami) and, on servers with API tokens, shows the
// sign-in form until a token is accepted (POST /api/v1/login sets the session cookie); and says so when the sign-in
// ends while the page is open (its token revoked, its login ended), offering the form again.
const API_ROOT = "/api/v1";

export async function whoami() {
  const response = await fetch(`${API_ROOT}/whoami`, { headers: { Accept: "application/json" } });
  if (response.status === 401) return null;
  if (!response.ok) throw new Error(`${response.status} ${response.statusText}`);
  return response.json();
}

async function signIn(token) {
  const response = await fetch(`${API_ROOT}/login`, {
    method: "POST",
    headers: { "Content-Type": "application/json" },
    body: JSON.stringify({ token }),
  });
  if (response.ok) return null;
  try {
    return (await response.json()).error.message;
  } catch {
    return `${response.status} ${response.statusText}`;
  }
}

// Resolves to the caller ({user, role, auth}) once signed in.
export async function ensureSignedIn(document) {
  const known = await whoami();
  if (known) return known;
  const dialog = document.getElementById("sign-in-dialog");
  const form = document.getElementById("sign-in-form");
  const input = document.getElementById("sign-in-token");
  const error = document.getElementById("sign-in-error");
  dialog.hidden = false;
  input.focus();
  return new Promise((resolve) => {
    const onSubmit = async (event) => {
      event.preventDefault();
      error.textContent = "";
      const problem = await signIn(input.value.trim());
      if (problem) {
        error.textContent = problem;
        return;
      }
      input.value = "";
      dialog.hidden = true;
      form.removeEventListener("submit", onSubmit);
      resolve(await whoami());
    };
    form.addEventListener("submit", onSubmit);
  });
}

// Calls onEnded(reason) for every answer 401 to a call of the API but the sign-in's own (POST /api/v1/login): a
// token revoked or taken out of the tokens file, a login ended or expired, is refused from the next request on
// (PROTOCOL.md 4.10). Every REST call of the page goes through fetch, so it is watched there, in one place.
export function watchSignIn(onEnded) {
  const plainFetch = window.fetch.bind(window);
  window.fetch = async (input, init) => {
    const response = await plainFetch(input, init);
    if (response.status === 401) {
      const url = new URL(input instanceof Request ? input.url : String(input), location.href);
      if (url.origin === location.origin && url.pathname.startsWith(`${API_ROOT}/`) &&
          url.pathname !== `${API_ROOT}/login`) {
        onEnded(`the server refused ${url.pathname} as not signed in (401)`);
      }
    }
    return response;
  };
}

let endedShown = false;

// The sign-in has ended: the form comes back over the page, saying why; a token accepted there reloads the page
// (a new session, the bag held given again to the same user). Shown once.
export function showSignInEnded(document, reason) {
  if (endedShown) return;
  endedShown = true;
  const dialog = document.getElementById("sign-in-dialog");
  const form = document.getElementById("sign-in-form");
  const input = document.getElementById("sign-in-token");
  const error = document.getElementById("sign-in-error");
  const note = document.getElementById("sign-in-ended");
  document.getElementById("sign-in-heading").textContent = "Signed out";
  note.textContent = `Your sign-in has ended: ${reason}. This page sends nothing more; sign in again to go on.`;
  note.hidden = false;
  document.body.dataset.signIn = "ended";
  dialog.hidden = false;
  input.focus();
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    error.textContent = "";
    const problem = await signIn(input.value.trim());
    if (problem) {
      error.textContent = problem;
      return;
    }
    window.location.reload();
  });
}

export async function signOut() {
  await fetch(`${API_ROOT}/logout`, { method: "POST" });
}
