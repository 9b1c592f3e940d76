// Starts Swagger UI on /docs (server/security_headers.py): a file of its own, because the page's
// Content-Security-Policy allows no inline script. SwaggerUIBundle comes from the swagger-ui-bundle
// package, served by this server.
const root = document.getElementById("swagger-ui");
window.ui = window.SwaggerUIBundle({
  url: root.dataset.openapiUrl,
  dom_id: "#swagger-ui",
  deepLinking: true,
  layout: "BaseLayout",
  presets: [window.SwaggerUIBundle.presets.apis],
  showExtensions: true,
  showCommonExtensions: true,
});
