# kubectl apply -k deploy/kubernetes/  (after creating the rayfarm-worker-key Secret)
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - master.yaml
  - workers.yaml
