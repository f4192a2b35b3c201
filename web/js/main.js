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
client = new UnveilClient({
  onTokenRevoked: () => signInEnded("the token it was made with was revoked"),
  // A session lost otherwise (a login that expired, a token removed while the session was away): whoami's 401,
  // if it comes, ends the sign-in through the watch.
  onConnectionLost: () => {
    if (caller.auth === "tokens") whoami().catch(() => {});
  },
});
window.unveil = client.inspection();
window.unveilCaller = caller;
