// Signing in: asks the server who the browser is (GET /api/v1/whoami) and, on servers with API tokens, shows the
// sign-in form until a token is accepted (POST /api/v1/login sets the session cookie).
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
    form.addEventListener("submit", async (event) => {
      event.preventDefault();
      error.textContent = "";
      const problem = await signIn(input.value.trim());
      if (problem) {
        error.textContent = problem;
        return;
      }
      input.value = "";
      dialog.hidden = true;
      resolve(await whoami());
    });
  });
}

export async function signOut() {
  await fetch(`${API_ROOT}/logout`, { method: "POST" });
}
