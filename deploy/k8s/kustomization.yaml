# `kubectl apply -k deploy/k8s`: every object, with the image name to set for the site's registry.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: unveil
resources:
  - namespace.yaml
  - configmap.yaml
  - data-pvc.yaml
  - deployment.yaml
  - service.yaml
  - ingress.yaml
  - pdb.yaml
images:
  - name: unveil
    newName: unveil
    newTag: cuda
