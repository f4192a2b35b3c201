// Entry point of the web client: signs in when the server asks for it, then starts the client and exposes a
// read-only view for inspection; a sign-in that ends meanwhile stops the client and is said on the page.
import { UnveilClient } from "./client.js";
import { ensureSignedIn, showSignInEnded, signOut, watchSignIn, whoami } from "./sign_in.js";

const caller = await ensureSignedIn(document);
const userLabel = document.getElementById("signed-in-user");
userLabel.textContent = `${caller.user} (${caller.role})`;
const signOutButton = document.getElementById("sign-out-button");
signOutButton.hidden = caller.auth !== "tokens";
signOutButton.addEventListener("click", async () => {
  await signOut();
  window.location.reload();
});
let client = null;
const signInEnded = (reason) => {
  client?.signedOut();
  showSignInEnded(document, reason);
};
if (caller.auth === "tokens") watchSignIn(signInEnded);
// What the page says for each close of the server's that ends the sign-in (PROTOCOL.md 5.1).
const SIGN_IN_ENDED = {
  "token revoked": "the token it was made with was revoked",
  "signed out": "its login was signed out",
  "login expired": "its login expired",
};
client = new UnveilClient({
  onSignInEnded: (reason) => signInEnded(SIGN_IN_ENDED[reason] ?? reason),
  // A session lost otherwise (a token removed while the session was away): whoami's 401, if it comes, ends the
  // sign-in through the watch.
  onConnectionLost: () => {
    if (caller.auth === "tokens") whoami().catch(() => {});
  },
});
window.unveil = client.inspection();
window.unveilCaller = caller;
